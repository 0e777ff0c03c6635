"""The exceptions interlace raises at its boundary."""

from __future__ import annotations

from typing import Any

# Longest value an error message repeats (characters); longer ones are cut in the middle.
MAX_VALUE_CHARS = 60


def short(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, so that no message echoes a huge value."""
    if isinstance(value, str) and len(value) > 4 * limit:
        value = value[: 2 * limit]  # repr of a 50 MB string is itself 50 MB
    elif isinstance(value, list | tuple) and len(value) > limit:
        value = list(value[:limit])
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[: limit // 2 - 2]} … {text[-(limit // 2 - 2):]} ({_size(value)})"


def _size(value: Any) -> str:
    try:
        return f"{len(value)} items" if not isinstance(value, str) else f"{len(value)} characters"
    except TypeError:
        return type(value).__name__


class InterlaceError(Exception):
    """Base class of every error interlace raises on purpose."""


class DesignError(InterlaceError, ValueError):
    """A design that cannot be solved as given.

    Names the field path and the value; ``errors`` holds every problem found as
    ``(path, message)`` pairs (``str(e)`` is one line per problem)."""

    def __init__(
        self,
        path: str,
        message: str,
        value: Any = None,
        errors: list[tuple[str, str]] | None = None,
    ):
        self.path = path
        self.value = value
        self.errors = errors if errors is not None else [(path, message)]
        lines = [f"{p}: {m}" if p else m for p, m in self.errors]
        super().__init__("\n".join(lines))


class SolveError(InterlaceError, RuntimeError):
    """A stage did not converge. Carries the stage, the solver's status and message, a hint,
    and the last iterate (a :class:`interlace.result.StageResult`) for inspection."""

    def __init__(
        self,
        stage: str,
        status: int,
        message: str,
        hint: str,
        last_iterate: Any = None,
        partial: Any = None,
        solver: str | None = None,
    ):
        if solver is None:  # the shell stage's pseudo-dynamics report -1: not an IPOPT status
            solver = "shell" if stage == "shell" and status == -1 else "IPOPT"
        self.stage = stage
        self.status = status
        self.ipopt_message = message
        self.hint = hint
        self.last_iterate = last_iterate
        self.partial = partial
        self.solver = solver
        word = f"{solver} status {status} ({message})" if solver == "IPOPT" else message
        super().__init__(f"stage {stage} failed: {word}. {hint}".rstrip())


class Interrupted(SolveError):
    """The solve was stopped by SIGINT (Ctrl-C) or its wall-clock limit; carries the last
    iterate like any :class:`SolveError`."""

    def __init__(self, stage: str, reason: str, last_iterate: Any = None, partial: Any = None):
        super().__init__(stage, -11, reason, "", last_iterate, partial, solver="interlace")
        self.reason = reason
