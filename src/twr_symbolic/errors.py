"""Errors a user can cause with a design choice; the message names the culprit."""

__all__ = ["DesignError"]


class DesignError(ValueError):
    """A controller design cannot be made: bad gains, weights, or an uncontrollable plant."""
