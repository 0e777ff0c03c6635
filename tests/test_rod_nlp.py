"""The one IPOPT adapter: options, inequalities, rejected trial points, statuses."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import interlace
from interlace import nlp


class Rosenbrock:
    """min (1 − x)² + 100 (y − x²)² subject to x² + y² ≤ r² (an inequality)."""

    def __init__(self, r2: float = 2.0):
        self.r2 = r2

    def objective(self, x: np.ndarray) -> float:
        return float((1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return np.array([-2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2), 200 * (x[1] - x[0] ** 2)])

    def constraints(self, x: np.ndarray) -> np.ndarray:
        return np.array([x[0] ** 2 + x[1] ** 2])

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0, 0]), np.array([0, 1])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return 2 * x

    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0, 1, 1]), np.array([0, 0, 1])

    def hessian(self, x: np.ndarray, lam: np.ndarray, sigma: float) -> np.ndarray:
        h = sigma * np.array([2 - 400 * (x[1] - 3 * x[0] ** 2), -400 * x[0], 200.0])
        return h + lam[0] * np.array([2.0, 0.0, 2.0])


def run(prob: Any, r2: float, **kw: Any) -> nlp.Outcome:
    big = np.full(2, 1e19)
    opts = {"print_level": 0, "sb": "yes", "tol": 1e-10, **kw.pop("options", {})}
    return nlp.solve(prob, np.array([-1.2, 1.0]), -big, big, np.array([-1e19]), np.array([r2]), opts, **kw)


def test_inequality_constrained_solve_with_exact_hessian() -> None:
    out = run(Rosenbrock(), 2.0)
    assert out.ok and out.iterations > 0 and out.evaluations > 0
    assert np.allclose(out.x, [1, 1], atol=1e-7)  # inside the disc
    out = run(Rosenbrock(), 0.5)  # the disc is active: x² + y² = 0.5
    assert out.ok
    assert out.x @ out.x == pytest.approx(0.5, abs=1e-8)
    assert out.hessian_seconds > 0


def test_limited_memory_needs_no_hessian() -> None:
    out = run(Rosenbrock(), 2.0, options={"hessian_approximation": "limited-memory", "max_iter": 500})
    assert out.ok and out.hessian_seconds == 0
    assert np.allclose(out.x, [1, 1], atol=1e-5)


def test_rejected_trial_points_are_avoided() -> None:
    """From (−1.2, 1) Newton's second trial step lands near (30, −58): refused, IPOPT
    cuts the step back and still reaches the minimum."""
    seen: list[np.ndarray] = []

    def reject(x: np.ndarray) -> bool:
        bad = bool(np.abs(x).max() > 5.0)
        if bad:
            seen.append(x.copy())
        return bad

    out = run(Rosenbrock(), 2.0, reject=reject)
    assert seen
    assert out.status in nlp.SUCCESS
    assert np.allclose(out.x, [1, 1], atol=1e-6)


def test_progress_events_and_stop() -> None:
    events: list[dict[str, Any]] = []
    out = run(Rosenbrock(), 2.0, stage="T", progress=lambda e: events.append(e) or len(events) < 3)
    assert events[0]["stage"] == "T" and {"iteration", "objective", "infeasibility"} <= set(events[0])
    assert out.status == 5
    with pytest.raises(interlace.SolveError) as err:
        nlp.raise_for_status(out, "T")
    assert err.value.status == 5 and "progress" in err.value.hint


def test_a_refused_option_is_a_design_error() -> None:
    with pytest.raises(interlace.DesignError, match="no_such_option"):
        run(Rosenbrock(), 2.0, options={"no_such_option": 1})


def test_rod_stages_run_with_limited_memory(crossing_pair: Any) -> None:
    """The paper's L-BFGS is still an option (it raised AttributeError before)."""
    res = interlace.solve(
        crossing_pair(edges=12),
        stages=("I",),
        ipopt_options={"hessian_approximation": "limited-memory", "max_iter": 3000},
        shell="never",
    )
    st = res.stages["I"]
    assert st.ipopt["status"] in (0, 1)
    assert st.ipopt["hessian_seconds"] == 0
    exact = interlace.solve(crossing_pair(edges=12), stages=("I",), shell="never").stages["I"]
    assert st.energy["total"] == pytest.approx(exact.energy["total"], rel=1e-5)


def test_an_exception_in_a_callback_stops_the_solve_and_is_raised() -> None:
    """Not an evaluation error: IPOPT stops at once (every later callback fails) and the
    exception comes out of solve, not a status."""
    calls: list[str] = []

    class Broken(Rosenbrock):
        def hessian(self, x: np.ndarray, lam: np.ndarray, sigma: float) -> np.ndarray:
            calls.append("hessian")
            if len(calls) == 2:
                raise RuntimeError("broken Hessian")
            return super().hessian(x, lam, sigma)

    with pytest.raises(RuntimeError, match="broken Hessian"):
        run(Broken(), 2.0)
    assert len(calls) == 2


def test_a_refused_starting_point_is_status_minus_13() -> None:
    out = run(Rosenbrock(), 2.0, reject=lambda x: True)
    assert out.status == -13 and not out.ok and out.iterations == 0
    with pytest.raises(interlace.SolveError, match="status -13"):
        nlp.raise_for_status(out, "x")


def test_starting_multipliers_are_handed_to_ipopt() -> None:
    """``mult_g0`` is IPOPT's starting multiplier under warm_start_init_point: a re-solve
    from the solution with its multipliers ends sooner than one from zero multipliers."""
    first = run(Rosenbrock(), 1.5)
    assert first.ok and first.mult_g is not None and abs(first.mult_g[0]) > 1e-3
    big = np.full(2, 1e19)
    opts = {"print_level": 0, "sb": "yes", "tol": 1e-10, "warm_start_init_point": "yes"}

    def resolve(mult: np.ndarray) -> nlp.Outcome:
        return nlp.solve(
            Rosenbrock(), first.x, -big, big, np.array([-1e19]), np.array([1.5]), opts, mult_g0=mult
        )

    again, cold = resolve(first.mult_g), resolve(np.zeros(1))
    assert again.ok and cold.ok
    assert np.abs(again.x - first.x).max() < 1e-8 and np.abs(cold.x - first.x).max() < 1e-8
    assert again.iterations < cold.iterations


def test_a_refused_option_prints_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    """Ipopt complains about a refused option on C stdout; the options are set inside
    one redirect of fd 1 (not one per option), and it still hushes that."""
    with pytest.raises(interlace.DesignError):
        run(Rosenbrock(), 2.0, options={"max_iter": 50, "no_such_option": 1})
    assert capfd.readouterr().out == ""


def test_starting_multipliers_of_the_wrong_length_are_refused() -> None:
    with pytest.raises(ValueError, match="mult_g0 has shape"):
        run(Rosenbrock(), 2.0, mult_g0=np.zeros(3))
