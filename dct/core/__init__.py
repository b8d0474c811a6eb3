"""The core every layer may use: errors, the recipe and its sections, seeding, text reading, step arrays."""
