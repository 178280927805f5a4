"""Exceptions shared across the physics package."""


class DivergenceError(FloatingPointError):
    """The integrated state became non-finite (the model diverged)."""
