"""One IPOPT adapter (cyipopt) for every constrained solve in interlace.

A solve hands :func:`solve` a *problem object* with cyipopt's callback protocol —
``objective``, ``gradient``, ``constraints``, ``jacobianstructure``, ``jacobian``,
``hessianstructure``, ``hessian`` and optionally ``intermediate`` — its variable
bounds, constraint bounds ``cl``/``cu`` (equal for equations, different for
inequalities) and IPOPT options. The adapter

* sets each option as IPOPT types it (:func:`add_option`: an integer given for a
  real-valued option is retried as float; a refused one is a :class:`DesignError`);
* leaves the Hessian callbacks out under ``hessian_approximation=limited-memory``;
* times the callbacks (``kernel`` for values and first derivatives, ``hessian``);
* turns a ``ValueError`` from a callback (a point the kernel refuses) and a trial
  point the optional ``reject(x)`` hook refuses into cyipopt's evaluation error,
  so that IPOPT backs off instead of failing;
* polls for a stop (SIGINT, the wall clock: :mod:`interlace.interrupt`) in every
  callback, not only between iterations (one iteration of a large design can take
  seconds). Once a stop is due, each callback answers at once with its own last value
  instead of calling the kernel, and the next ``intermediate`` stops IPOPT (status 5,
  the current iterate). Stale but well-formed values, not an exception: cyipopt
  answers a raising callback with IPOPT's output left unset, and factorising such a
  garbage Hessian took minutes (measured: 65 s and 229 s to stop on a 16 000-edge
  gridshell);
* emits progress events ``{"stage", "iteration", "objective", "infeasibility",
  "dual_infeasibility"}`` when the problem has no ``intermediate`` of its own
  (returning ``False`` from ``progress`` stops the solve);
* returns an :class:`Outcome`; :func:`raise_for_status` maps a non-success status
  to :class:`SolveError` with a hint.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from . import interrupt
from .errors import DesignError, SolveError

Progress = Callable[[dict[str, Any]], Any]
SUCCESS = (0, 1)  # Solve_Succeeded, Solved_To_Acceptable_Level

HINTS = {
    -1: "Raise the iteration limit (--ipopt max_iter=20000), or use fewer edges.",
    -2: "The restoration phase failed: the constraints may be incompatible; check that "
    "overlap handles and offsets can be reached by the panels.",
    -3: "The step became too small: try --ipopt tol=1e-7, or fewer edges.",
    -4: "The CPU time limit was reached: raise --ipopt max_cpu_time.",
    2: "The constraints are locally infeasible: an overlap may ask for more than the "
    "panels can reach; check handles, offsets and the overlap order.",
    3: "The search direction became too small: try --ipopt tol=1e-7.",
    4: "The iterates diverged: check the design's scale (metres, pascals).",
    5: "Stopped by the progress callback.",
    -13: "A non-finite value appeared: the panels may have folded back on themselves.",
}


class Problem(Protocol):
    """cyipopt's callback protocol (``intermediate`` optional)."""

    def objective(self, x: np.ndarray) -> float: ...
    def gradient(self, x: np.ndarray) -> np.ndarray: ...
    def constraints(self, x: np.ndarray) -> np.ndarray: ...
    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]: ...
    def jacobian(self, x: np.ndarray) -> np.ndarray: ...
    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]: ...
    def hessian(self, x: np.ndarray, lagrange: np.ndarray, obj_factor: float) -> np.ndarray: ...


@dataclass
class Outcome:
    """What one IPOPT run returned."""

    x: np.ndarray
    status: int
    message: str
    iterations: int
    mult_g: np.ndarray | None
    seconds: float  # wall time of the whole run
    kernel_seconds: float  # objective, gradient, constraints, Jacobian
    hessian_seconds: float
    evaluations: int
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in SUCCESS


class _Callbacks:
    """Times and guards a problem's callbacks for cyipopt (no Hessian)."""

    def __init__(
        self, problem: Any, stage: str, progress: Progress | None, reject: Callable[[np.ndarray], bool] | None
    ) -> None:
        self.p: Problem = problem
        self.stage = stage
        self.progress = progress
        self.reject = reject
        self.seconds = {"kernel": 0.0, "hessian": 0.0}
        self.calls = 0
        self.iterations = 0
        self._own_intermediate = getattr(problem, "intermediate", None)
        self._last: dict[str, Any] = {}  # each callback's last value, answered once a stop is due

    def _timed(self, kind: str, name: str, f: Callable[..., Any], *args: Any) -> Any:
        import cyipopt

        if name in self._last and interrupt.stop_reason() is not None:
            return self._last[name]
        t = time.perf_counter()
        try:
            out = f(*args)
        except ValueError as e:  # a point the kernel refuses: let IPOPT back off
            raise cyipopt.CyIpoptEvaluationError(str(e)) from None
        finally:
            self.seconds[kind] += time.perf_counter() - t
            self.calls += 1
        self._last[name] = out
        return out

    def objective(self, x: np.ndarray) -> float:
        if self.reject is not None and self.reject(x):
            import cyipopt

            raise cyipopt.CyIpoptEvaluationError("trial point rejected")
        return float(self._timed("kernel", "objective", self.p.objective, x))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self._timed("kernel", "gradient", self.p.gradient, x))

    def constraints(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self._timed("kernel", "constraints", self.p.constraints, x))

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.p.jacobianstructure()

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self._timed("kernel", "jacobian", self.p.jacobian, x))

    def intermediate(
        self, alg_mod: int, iter_count: int, obj_value: float, inf_pr: float, *rest: Any
    ) -> bool:
        self.iterations = iter_count
        if interrupt.stop_reason() is not None:
            return False
        if self._own_intermediate is not None:
            keep = self._own_intermediate(alg_mod, iter_count, obj_value, inf_pr, *rest)
            return keep is not False
        if self.progress is not None:
            event = {
                "stage": self.stage,
                "iteration": iter_count,
                "objective": obj_value,
                "infeasibility": inf_pr,
                "dual_infeasibility": rest[0],
            }
            return self.progress(event) is not False
        return True


class _CallbacksWithHessian(_Callbacks):
    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.p.hessianstructure()

    def hessian(self, x: np.ndarray, lagrange: np.ndarray, obj_factor: float) -> np.ndarray:
        return np.asarray(self._timed("hessian", "hessian", self.p.hessian, x, lagrange, obj_factor))


def solve(
    problem: Any,
    x0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    cl: np.ndarray,
    cu: np.ndarray,
    options: dict[str, Any],
    *,
    stage: str = "",
    progress: Progress | None = None,
    reject: Callable[[np.ndarray], bool] | None = None,
) -> Outcome:
    """Runs IPOPT once from ``x0``; never raises for a failed solve (see
    :func:`raise_for_status`), only for a refused option."""
    import cyipopt

    t0 = time.perf_counter()
    exact = options.get("hessian_approximation", "exact") == "exact"
    cb = (_CallbacksWithHessian if exact else _Callbacks)(problem, stage, progress, reject)
    nlp = cyipopt.Problem(n=len(x0), m=len(cl), problem_obj=cb, lb=lb, ub=ub, cl=cl, cu=cu)
    for key, value in options.items():
        add_option(nlp, key, value)
    try:
        x, info = nlp.solve(np.asarray(x0, dtype=float))
    except cyipopt.CyIpoptEvaluationError as e:  # at the starting point
        x, info = np.asarray(x0, dtype=float), {"status": -13, "status_msg": str(e), "mult_g": None}
    message = info["status_msg"]
    message = message.decode() if isinstance(message, bytes) else str(message)
    mult_g = info.get("mult_g")
    return Outcome(
        x=np.asarray(x, dtype=float),
        status=int(info["status"]),
        message=message,
        iterations=cb.iterations,
        mult_g=None if mult_g is None else np.asarray(mult_g, dtype=float),
        seconds=time.perf_counter() - t0,
        kernel_seconds=cb.seconds["kernel"],
        hessian_seconds=cb.seconds["hessian"],
        evaluations=cb.calls,
        info=info,
    )


def raise_for_status(outcome: Outcome, stage: str, last_iterate: Any = None) -> None:
    """A :class:`SolveError` with IPOPT's status, message and a hint, unless it succeeded."""
    if not outcome.ok:
        hint = HINTS.get(outcome.status, "Try other IPOPT options (--ipopt).")
        raise SolveError(stage, outcome.status, outcome.message, hint, last_iterate)


@contextlib.contextmanager
def _silenced_stdout() -> Iterator[None]:
    """Ipopt prints its complaint about a refused option to C stdout; hush it."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def add_option(nlp: Any, key: str, value: Any) -> None:
    """Sets one IPOPT option; an integer given for a real-valued option is retried as float."""
    tries = [value]
    if isinstance(value, int) and not isinstance(value, bool):
        tries.append(float(value))
    for v in tries:
        try:
            with _silenced_stdout():
                nlp.add_option(key, v)
            return
        except TypeError:
            pass
    raise DesignError(
        f"ipopt option {key!r}",
        f"{value!r} was refused by IPOPT: unknown option or wrong type (see the Ipopt options reference)",
        value,
    )
