"""Errors the CLI turns into a clear message (no traceback): each says what to change."""

from __future__ import annotations


class LearnerError(Exception):
    """Base of every error the learner reports to the user."""


class ConfigError(LearnerError):
    """A bad configuration key, value or file."""


class StoreError(LearnerError):
    """A campaign store that cannot be opened, or does not match the command resuming it."""


class EvaluatorError(LearnerError):
    """An evaluator that cannot start or lost its workers or loops for good."""


class ReplayDivergenceError(StoreError):
    """The campaign asked for an evaluation other than the one its store recorded at that index."""
