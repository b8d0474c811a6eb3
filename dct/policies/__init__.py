"""Shipped policies: a trained learner's acting nets as plain state dicts, with the recipe it came from."""
