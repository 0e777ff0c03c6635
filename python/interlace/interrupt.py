"""Stopping a solve cleanly: SIGINT (Ctrl-C) and a wall-clock limit as one flag.

The solvers run in C (IPOPT) and Rust (the shell stage) and only call back into Python
between iterations or every few steps; an exception raised there is easy to lose. So
while a :class:`Watch` is active, SIGINT only sets a flag, and every progress callback
the pipeline hands to a solver (:meth:`Watch.wrap`) returns ``False`` — the solvers'
"stop" — once the flag is set or the deadline has passed. The pipeline then raises
:class:`interlace.errors.Interrupted` with the last iterate. A second SIGINT raises
``KeyboardInterrupt`` at once.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any

Progress = Callable[[dict[str, Any]], Any]

_active: Watch | None = None


class Watch:
    """Context manager: while active, SIGINT and ``time_limit`` (seconds) request a stop."""

    def __init__(self, time_limit: float | None = None) -> None:
        if time_limit is not None and not time_limit > 0:
            raise ValueError(f"time_limit must be > 0 seconds, got {time_limit!r}")
        self.time_limit = time_limit
        self.deadline = None if time_limit is None else time.monotonic() + time_limit
        self.reason: str | None = None
        self._previous: Any = None
        self._installed = False
        self._outer: Watch | None = None

    def __enter__(self) -> Watch:
        global _active
        self._outer, _active = _active, self
        main = threading.current_thread() is threading.main_thread()
        # A process started with SIGINT ignored (a shell's background job, nohup) keeps
        # ignoring it, as Unix programs do: the solve must not be the one part it stops.
        if main and self._outer is None and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            self._installed = True
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        global _active
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
        _active = self._outer

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        if self.reason is not None and self.reason.startswith("interrupted"):
            raise KeyboardInterrupt  # the second Ctrl-C: stop now
        self.reason = "interrupted (SIGINT)"

    def stop_reason(self) -> str | None:
        """Why the solve should stop, or None."""
        if self.reason is None and self.deadline is not None and time.monotonic() > self.deadline:
            self.reason = f"the wall-clock limit of {self.time_limit:g} s was reached"
        return self.reason

    def wrap(self, progress: Progress | None) -> Progress:
        """A progress callback that also asks the solver to stop when a stop is due."""

        def watched(event: dict[str, Any]) -> Any:
            keep = progress(event) if progress is not None else True
            if self.stop_reason() is not None:
                return False
            return keep

        return watched


def stop_reason() -> str | None:
    """The active watch's reason to stop (None when nothing asks for a stop)."""
    return _active.stop_reason() if _active is not None else None
