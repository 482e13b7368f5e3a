"""The coarse-graining's exceptions."""

from __future__ import annotations


class CoarseGrainError(ValueError):
    """Bad input to the coarse-graining (the message names the argument and what is wrong)."""


class EventLogError(CoarseGrainError):
    """The event log does not match the snapshots (the message names the particle and time)."""
