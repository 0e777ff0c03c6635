"""One IPOPT adapter for every constrained solve in interlace.

It calls Ipopt's C interface (``IpStdCInterface.h``: CreateIpoptProblem, the Add*Option
calls, SetIntermediateCallback, IpoptSolve) through :mod:`ctypes`, in the library
cyipopt links (``libipopt``). cyipopt itself copied every returned value into Ipopt's
buffers one Python-level index at a time: ~50 ns per Hessian entry, 0.8 ms of every
gridshell Hessian (14 640 entries), as long as the kernel's own evaluation, and as
much again per solve for the sparsity structures; importing it also imports
scipy.optimize (~0.35 s before a first solve). Here values go in by one numpy copy
into Ipopt's memory.

A solve hands :func:`solve` a *problem object* with cyipopt's callback protocol —
``objective``, ``gradient``, ``constraints``, ``jacobianstructure``, ``jacobian``,
``hessianstructure``, ``hessian`` and optionally ``intermediate`` — its variable
bounds, constraint bounds ``cl``/``cu`` (equal for equations, different for
inequalities) and IPOPT options. The adapter

* sets each option as IPOPT types it (:func:`add_option`: an integer given for a
  real-valued option is retried as float; a refused one is a :class:`DesignError`);
* leaves the Hessian callbacks out under ``hessian_approximation=limited-memory``;
* times the callbacks (``kernel`` for values and first derivatives, ``hessian``);
* turns a ``ValueError`` from a callback (a point the kernel refuses), an
  :class:`EvaluationError` and a trial point
  the optional ``reject(x)`` hook refuses into a failed evaluation, so that IPOPT
  backs off instead of failing; any other exception stops IPOPT and is raised again
  once it returned;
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
import ctypes
import ctypes.util
import os
import subprocess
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
    -3: "IPOPT could not compute a search direction (its linear solver failed on the KKT "
    "system): try --ipopt linear_solver=mumps (Debian's MUMPS instead of interlace's own "
    "solver), --ipopt tol=1e-7, or fewer edges.",
    -4: "The CPU time limit was reached: raise --ipopt max_cpu_time.",
    2: "The constraints are locally infeasible: an overlap may ask for more than the "
    "panels can reach; check handles, offsets and the overlap order.",
    3: "The search direction became too small: try --ipopt tol=1e-7.",
    4: "The iterates diverged: check the design's scale (metres, pascals).",
    5: "Stopped by the progress callback.",
    -12: "IPOPT refused an option when the solve started: most often a linear_solver it "
    "cannot load (the HSL solvers ma27, ma57, ma77, ma86, ma97 need HSL's own library); "
    "--ipopt linear_solver=mumps always works.",
    -13: "A non-finite value appeared: the panels may have folded back on themselves.",
}


class EvaluationError(Exception):
    """Raised by a callback for a point it cannot evaluate: IPOPT cuts the step back."""


def _is_evaluation_error(e: BaseException) -> bool:
    return isinstance(e, EvaluationError)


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
        if name in self._last and interrupt.stop_reason() is not None:
            return self._last[name]
        t = time.perf_counter()
        try:
            out = f(*args)
        except ValueError as e:  # a point the kernel refuses: let IPOPT back off
            raise EvaluationError(str(e)) from None
        finally:
            self.seconds[kind] += time.perf_counter() - t
            self.calls += 1
        self._last[name] = out
        return out

    def objective(self, x: np.ndarray) -> float:
        if self.reject is not None and self.reject(x):
            raise EvaluationError("trial point rejected")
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
    mult_g0: np.ndarray | None = None,
) -> Outcome:
    """Runs IPOPT once from ``x0``; never raises for a failed solve (see
    :func:`raise_for_status`), only for a refused option. ``mult_g0`` are the starting
    constraint multipliers IPOPT takes under ``warm_start_init_point=yes``."""
    t0 = time.perf_counter()
    exact = options.get("hessian_approximation", "exact") == "exact"
    cb = (_CallbacksWithHessian if exact else _Callbacks)(problem, stage, progress, reject)
    run = _Run(cb, len(x0), len(cl), exact)
    try:
        run.create(lb, ub, cl, cu)
        # One redirect for all options (one per option cost ~20 µs each, ~0.3 ms a solve).
        with _silenced_stdout():
            for key, value in options.items():
                add_option(run, key, value)
        x, info = run.solve(np.asarray(x0, dtype=float), mult_g0)
    finally:
        run.close()
    message = info["status_msg"]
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


# Ipopt's own descriptions of its return statuses (ApplicationReturnStatus).
STATUS_MESSAGES = {
    0: "Algorithm terminated successfully at a locally optimal point, satisfying the convergence "
    "tolerances (can be specified by options).",
    1: 'Algorithm stopped at a point that was converged, not to "desired" tolerances, but to '
    '"acceptable" tolerances (see the acceptable-... options).',
    2: "Algorithm converged to a point of local infeasibility. Problem may be infeasible.",
    3: "Algorithm proceeds with very little progress.",
    4: "It seems that the iterates diverge.",
    5: "The user call-back function intermediate_callback returned false, i.e., the user code "
    "requested a premature termination of the optimization.",
    6: "Feasible point for square problem found.",
    -1: "Maximum number of iterations exceeded (can be specified by an option).",
    -2: "Restoration phase failed, algorithm doesn't know how to proceed.",
    -3: "An unrecoverable error occurred while Ipopt tried to compute the search direction.",
    -4: "Maximum CPU time exceeded.",
    -10: "Problem has too few degrees of freedom.",
    -11: "Invalid problem definition.",
    -12: "Invalid option encountered.",
    -13: "Algorithm received an invalid number (such as NaN or Inf) from the NLP; see also option "
    "check_derivatives_for_naninf.",
    -100: "Some uncaught Ipopt exception encountered.",
    -101: "Unknown Exception caught in Ipopt.",
    -102: "Not enough memory.",
    -199: "An unknown internal error occurred.",
}

# The C interface's types: Index = int, Number = double. Bool is int up to Ipopt 3.13 and
# C bool from 3.14; results are read as c_bool (the low byte, right for both) and the
# callbacks return int 0/1 (the low byte again). Pointers as addresses (c_void_p):
# wrapping them as numpy arrays is cheaper than through POINTER(c_double).
_I, _D, _P = ctypes.c_int, ctypes.c_double, ctypes.c_void_p
_EVAL_F = ctypes.CFUNCTYPE(_I, _I, _P, _I, _P, _P)
_EVAL_GRAD_F = ctypes.CFUNCTYPE(_I, _I, _P, _I, _P, _P)
_EVAL_G = ctypes.CFUNCTYPE(_I, _I, _P, _I, _I, _P, _P)
_EVAL_JAC_G = ctypes.CFUNCTYPE(_I, _I, _P, _I, _I, _I, _P, _P, _P, _P)
_EVAL_H = ctypes.CFUNCTYPE(_I, _I, _P, _I, _D, _I, _P, _I, _I, _P, _P, _P, _P)
_INTERMEDIATE = ctypes.CFUNCTYPE(_I, _I, _I, _D, _D, _D, _D, _D, _D, _D, _D, _I, _P)
_library: ctypes.PyDLL | None = None


def _find_library() -> str:
    """libipopt: ``INTERLACE_IPOPT_LIBRARY``, the linker's search path, or pkg-config's libdir."""
    named = os.environ.get("INTERLACE_IPOPT_LIBRARY")
    if named:
        return named
    found = ctypes.util.find_library("ipopt")
    if found:
        return found
    try:
        libdir = subprocess.run(
            ["pkg-config", "--variable=libdir", "ipopt"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        libdir = ""
    for name in ("libipopt.so", "libipopt.dylib", "libipopt.so.3", "libipopt.so.1"):
        if libdir and os.path.exists(os.path.join(libdir, name)):
            return os.path.join(libdir, name)
    raise SolveError(
        "ipopt", -199, "the Ipopt library (libipopt) was not found",
        "Install Ipopt (bash scripts/setup.sh) or set INTERLACE_IPOPT_LIBRARY to libipopt's path.",
    )


def library() -> ctypes.PyDLL:
    """Ipopt's C interface, loaded once per process. As a PyDLL, calls keep the GIL (as
    cyipopt did): MUMPS is not thread-safe, so two threads must not solve at once."""
    global _library
    if _library is None:
        lib = ctypes.PyDLL(_find_library())
        lib.CreateIpoptProblem.restype = _P
        lib.CreateIpoptProblem.argtypes = [_I, _P, _P, _I, _P, _P, _I, _I, _I, _P, _P, _P, _P, _P]
        lib.FreeIpoptProblem.argtypes = [_P]
        lib.FreeIpoptProblem.restype = None
        for name, kind in (("Str", ctypes.c_char_p), ("Num", _D), ("Int", _I)):
            f = getattr(lib, f"AddIpopt{name}Option")
            f.argtypes, f.restype = [_P, ctypes.c_char_p, kind], ctypes.c_bool
        lib.SetIntermediateCallback.argtypes, lib.SetIntermediateCallback.restype = [_P, _P], ctypes.c_bool
        lib.IpoptSolve.argtypes = [_P] * 8
        lib.IpoptSolve.restype = _I
        _library = lib
    return _library


def _view(address: int | None, n: int) -> np.ndarray:
    """Ipopt's buffer of n doubles at ``address`` as a numpy array (no copy)."""
    if n == 0 or not address:
        return np.zeros(0)
    buf: Any = (ctypes.c_double * n).from_address(address)
    return np.frombuffer(buf, dtype=np.float64)


def _index_view(address: int, n: int) -> np.ndarray:
    buf: Any = (ctypes.c_int * n).from_address(address)
    return np.frombuffer(buf, dtype=np.intc)


class _Run:
    """One Ipopt problem over a _Callbacks object: the C callbacks, options, the solve.
    An exception other than an evaluation error is kept, makes every later callback
    fail and the next iteration stop, and is raised again after IpoptSolve."""

    def __init__(self, cb: _Callbacks, n: int, m: int, exact: bool) -> None:
        self.cb, self.n, self.m, self.exact = cb, n, m, exact
        self.lib = library()
        self.handle: int | None = None
        self.error: BaseException | None = None
        self._views: dict[tuple[int, int], np.ndarray] = {}
        self.jac = tuple(np.asarray(a, dtype=np.intc).ravel() for a in cb.jacobianstructure())
        self.hess = (
            tuple(np.asarray(a, dtype=np.intc).ravel() for a in cb.hessianstructure())  # type: ignore[attr-defined]
            if exact
            else (np.zeros(0, np.intc), np.zeros(0, np.intc))
        )
        # Kept referenced for as long as Ipopt may call them.
        self.fns = (
            _EVAL_F(self._f),
            _EVAL_G(self._g),
            _EVAL_GRAD_F(self._grad),
            _EVAL_JAC_G(self._jac),
            _EVAL_H(self._h),
            _INTERMEDIATE(self._intermediate),
        )

    def _guard(self, f: Callable[[], None]) -> int:
        if self.error is not None:
            return 0
        try:
            f()
            return 1
        except BaseException as e:  # noqa: BLE001 - kept and raised after IpoptSolve
            if not _is_evaluation_error(e):
                self.error = e
            return 0

    def _buf(self, address: int, n: int) -> np.ndarray:
        """Ipopt's buffer at ``address`` as a numpy view, kept by address: Ipopt hands
        the callbacks the same few vectors again and again, and a view costs ~3 µs
        (a ctypes array, then numpy's wrapper). A kept view is only used when Ipopt
        passes its address again, so it points at memory Ipopt owns at that time."""
        key = (address, n)
        v = self._views.get(key)
        if v is None:
            v = self._views[key] = _view(address, n)
        return v

    def _x(self, address: int) -> np.ndarray:
        return self._buf(address, self.n).copy()

    def _f(self, n: int, x: int, new_x: int, out: int, user: int) -> int:
        def run() -> None:
            self._buf(out, 1)[0] = self.cb.objective(self._x(x))

        return self._guard(run)

    def _grad(self, n: int, x: int, new_x: int, out: int, user: int) -> int:
        def run() -> None:
            self._buf(out, self.n)[:] = self.cb.gradient(self._x(x))

        return self._guard(run)

    def _g(self, n: int, x: int, new_x: int, m: int, out: int, user: int) -> int:
        def run() -> None:
            if self.m:
                self._buf(out, self.m)[:] = self.cb.constraints(self._x(x))

        return self._guard(run)

    def _jac(self, n: int, x: int, new_x: int, m: int, nele: int, rows: int, cols: int, values: int, user: int) -> int:
        def run() -> None:
            if not values:
                _index_view(rows, nele)[:] = self.jac[0]
                _index_view(cols, nele)[:] = self.jac[1]
            else:
                self._buf(values, nele)[:] = self.cb.jacobian(self._x(x))

        return self._guard(run) if nele else 1

    def _h(
        self, n: int, x: int, new_x: int, sigma: float, m: int, lam: int, new_lam: int,
        nele: int, rows: int, cols: int, values: int, user: int,
    ) -> int:
        if not self.exact:
            return 0

        def run() -> None:
            if not values:
                _index_view(rows, nele)[:] = self.hess[0]
                _index_view(cols, nele)[:] = self.hess[1]
            else:
                lagrange = self._buf(lam, self.m).copy()
                h = self.cb.hessian(self._x(x), lagrange, sigma)  # type: ignore[attr-defined]
                self._buf(values, nele)[:] = h

        return self._guard(run) if nele else 1

    def _intermediate(
        self, alg_mod: int, it: int, obj: float, inf_pr: float, inf_du: float, mu: float,
        d_norm: float, reg: float, alpha_du: float, alpha_pr: float, ls: int, user: int,
    ) -> int:
        keep = [False]

        def run() -> None:
            keep[0] = bool(
                self.cb.intermediate(alg_mod, it, obj, inf_pr, inf_du, mu, d_norm, reg, alpha_du, alpha_pr, ls)
            )

        return 1 if self._guard(run) and keep[0] else 0

    def create(self, lb: np.ndarray, ub: np.ndarray, cl: np.ndarray, cu: np.ndarray) -> None:
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (lb, ub, cl, cu)]
        for a, want, what in zip(arrays, (self.n, self.n, self.m, self.m), ("lb", "ub", "cl", "cu"), strict=True):
            if a.shape != (want,):
                raise ValueError(f"{what} has shape {a.shape}, expected ({want},)")
        ptr = [a.ctypes.data if a.size else None for a in arrays]
        fns = [ctypes.cast(f, _P) for f in self.fns]
        self.handle = self.lib.CreateIpoptProblem(
            self.n, ptr[0], ptr[1], self.m, ptr[2], ptr[3], len(self.jac[0]), len(self.hess[0]), 0, *fns[:5]
        )
        if not self.handle:
            raise SolveError("ipopt", -11, "Ipopt refused the problem's dimensions or bounds", "")
        self.lib.SetIntermediateCallback(self.handle, fns[5])

    def add(self, key: str, value: Any) -> bool:
        """One option as IPOPT types it; False when refused (IPOPT then prints to C
        stdout: :func:`solve` sets the options inside :func:`_silenced_stdout`)."""
        k = key.encode()
        if isinstance(value, str):
            return bool(self.lib.AddIpoptStrOption(self.handle, k, value.encode()))
        if isinstance(value, bool):
            return False
        if isinstance(value, int):
            return bool(self.lib.AddIpoptIntOption(self.handle, k, value))
        if isinstance(value, float):
            return bool(self.lib.AddIpoptNumOption(self.handle, k, value))
        return False

    def solve(self, x0: np.ndarray, mult_g0: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        x = np.array(x0, dtype=np.float64)
        g = np.zeros(self.m)
        obj = ctypes.c_double(0.0)
        mult_g, zl, zu = np.zeros(self.m), np.zeros(self.n), np.zeros(self.n)
        if mult_g0 is not None:
            m0 = np.asarray(mult_g0, dtype=np.float64)
            if m0.shape != (self.m,):
                raise ValueError(f"mult_g0 has shape {m0.shape}, expected ({self.m},)")
            mult_g[:] = m0
        addr = [a.ctypes.data if a.size else None for a in (x, g, mult_g, zl, zu)]
        status = int(
            self.lib.IpoptSolve(self.handle, addr[0], addr[1], ctypes.addressof(obj), addr[2], addr[3], addr[4], None)
        )
        if self.error is not None:
            raise self.error
        info = {
            "x": x,
            "g": g,
            "obj_val": obj.value,
            "mult_g": mult_g,
            "mult_x_L": zl,
            "mult_x_U": zu,
            "status": status,
            "status_msg": STATUS_MESSAGES.get(status, f"Ipopt status {status}"),
        }
        return x, info

    def close(self) -> None:
        if self.handle:
            self.lib.FreeIpoptProblem(self.handle)
            self.handle = None


def raise_for_status(
    outcome: Outcome, stage: str, last_iterate: Any = None, options: dict[str, Any] | None = None
) -> None:
    """A :class:`SolveError` with IPOPT's status, message and a hint, unless it succeeded.
    ``options``: the caller's own IPOPT options, named in the hint where one was refused."""
    if not outcome.ok:
        hint = HINTS.get(outcome.status, "Try other IPOPT options (--ipopt).")
        solver = (options or {}).get("linear_solver")
        if outcome.status == -12 and solver is not None:
            # The caller's own choice, refused before the first iteration: an argument error.
            raise DesignError(
                "ipopt_options.linear_solver",
                f"{solver!r} is not available in this Ipopt (the HSL solvers need HSL's own "
                "library): use --ipopt linear_solver=mumps, or leave it out for interlace's own "
                "solver (pardiso)",
                solver,
            )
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
        if nlp.add(key, v):
            return
    raise DesignError(
        f"ipopt option {key!r}",
        f"{value!r} was refused by IPOPT: unknown option or wrong type (see the Ipopt options reference)",
        value,
    )
