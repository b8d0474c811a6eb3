"""What drives episodes: the vector env, evaluate, train, checkpoint evals, stress, oracle, yardsticks."""
