"""The exceptions interlace raises at its boundary."""

from __future__ import annotations

from typing import Any


class InterlaceError(Exception):
    """Base class of every error interlace raises on purpose."""


class DesignError(InterlaceError, ValueError):
    """A design that cannot be solved as given: names the field path and the value."""

    def __init__(self, path: str, message: str, value: Any = None):
        self.path = path
        self.value = value
        super().__init__(f"{path}: {message}" if path else message)


class SolveError(InterlaceError, RuntimeError):
    """A stage did not converge. Carries the stage, IPOPT's status and message, a hint,
    and the last iterate (a :class:`interlace.result.StageResult`) for inspection."""

    def __init__(
        self,
        stage: str,
        status: int,
        message: str,
        hint: str,
        last_iterate: Any = None,
        partial: Any = None,
    ):
        self.stage = stage
        self.status = status
        self.ipopt_message = message
        self.hint = hint
        self.last_iterate = last_iterate
        self.partial = partial
        super().__init__(f"stage {stage} failed: IPOPT status {status} ({message}). {hint}".rstrip())
