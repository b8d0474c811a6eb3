"""`dct tune`: seeded Optuna studies of the classical controllers' gains on a recipe's training episodes."""
