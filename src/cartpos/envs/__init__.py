"""Gymnasium shells over the cart: the env, the vector env, their wrappers and array rewards."""
