"""Shaker placement: the gradient-projection solver (simulator-free), the problem, evaluation, the record."""
