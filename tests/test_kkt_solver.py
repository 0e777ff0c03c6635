"""interlace's own KKT solver (crates/kkt) behind Pardiso's C entry points in _core:
Ipopt's ``linear_solver pardiso`` finds it, and it reaches MUMPS's equilibria."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import _core
from interlace.stages import run_stages

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

_I = ctypes.c_int
_IP = ctypes.POINTER(ctypes.c_int)
_DP = ctypes.POINTER(ctypes.c_double)


def test_ipopt_with_linear_solver_pardiso_uses_ours_and_lands_where_mumps_does() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json")
    before = _core.pardiso_calls()
    _, mumps = run_stages(d, ipopt_options={"linear_solver": "mumps"})
    assert _core.pardiso_calls() == before, "MUMPS must not touch our solver"
    _, ours = run_stages(d, ipopt_options={"linear_solver": "pardiso"})
    analyses, factorizations, solves = (a - b for a, b in zip(_core.pardiso_calls(), before, strict=True))
    assert analyses >= 3 and factorizations >= 3 * analyses // 3 and solves > factorizations // 2
    for stage in ("I", "II", "III"):
        a, b = mumps[stage].energy["total"], ours[stage].energy["total"]
        assert abs(a - b) <= 1e-9 * abs(a), (stage, a, b)
        for pa, pb in zip(mumps[stage].panels, ours[stage].panels, strict=True):
            np.testing.assert_allclose(pb.vertices, pa.vertices, rtol=0, atol=1e-7)


def _pardiso() -> ctypes.CDLL:
    # Ipopt's loader opens the library by this name: glibc returns the already
    # loaded _core, whose SONAME it is.
    lib = ctypes.CDLL("libpardiso.so")
    assert ctypes.cast(lib.pardiso, ctypes.c_void_p).value == ctypes.cast(
        ctypes.CDLL(_core.__file__).pardiso, ctypes.c_void_p
    ).value
    return lib


def _call(lib: ctypes.CDLL, pt: ctypes.Array, phase: int, ia: list[int], ja: list[int], a: list[float],
          iparm: ctypes.Array, b: list[float] | None = None) -> tuple[int, list[float]]:
    n = len(ia) - 1
    one, mtype, nrhs, msg = _I(1), _I(-2), _I(1), _I(0)
    ia_c, ja_c, a_c = (_I * len(ia))(*ia), (_I * len(ja))(*ja), (ctypes.c_double * len(a))(*a)
    b_c = (ctypes.c_double * n)(*(b or [0.0] * n))
    x_c = (ctypes.c_double * n)()
    err, perm = _I(0), _I(0)
    dparm = (ctypes.c_double * 64)()
    lib.pardiso(pt, ctypes.byref(one), ctypes.byref(one), ctypes.byref(mtype), ctypes.byref(_I(phase)),
                ctypes.byref(_I(n)), a_c, ia_c, ja_c, ctypes.byref(perm), ctypes.byref(nrhs), iparm,
                ctypes.byref(msg), b_c, x_c, ctypes.byref(err), dparm)
    return err.value, list(b_c)


def test_the_c_entry_points_report_inertia_solve_and_refuse_a_bad_pattern() -> None:
    lib = _pardiso()
    pt = (ctypes.c_void_p * 64)(*([12345] * 64))  # uninitialised, as Ipopt hands it
    iparm = (_I * 64)()
    dparm = (ctypes.c_double * 64)()
    err = _I(7)
    lib.pardisoinit(pt, ctypes.byref(_I(-2)), ctypes.byref(_I(0)), iparm, dparm, ctypes.byref(err))
    assert err.value == 0 and all(p is None for p in pt)
    iparm[5] = 1  # the solution overwrites B, as Ipopt asks
    # [[2, 1, 1], [1, 0, 0], [1, 0, -1]] by its upper triangle, 1-based rows; a
    # constraint-like zero diagonal in row 2.
    ia, ja, a = [1, 4, 5, 6], [1, 2, 3, 2, 3], [2.0, 1.0, 1.0, 0.0, -1.0]
    assert _call(lib, pt, 11, ia, ja, a, iparm)[0] == 0
    assert pt[0] is not None
    assert _call(lib, pt, 22, ia, ja, a, iparm)[0] == 0
    dense = np.array([[2.0, 1, 1], [1, 0, 0], [1, 0, -1]])
    eig = np.linalg.eigvalsh(dense)
    assert (iparm[21], iparm[22], iparm[13]) == ((eig > 0).sum(), (eig < 0).sum(), 0)
    code, x = _call(lib, pt, 33, ia, ja, a, iparm, b=[1.0, 2.0, 3.0])
    assert code == 0
    np.testing.assert_allclose(x, np.linalg.solve(dense, [1.0, 2.0, 3.0]), rtol=1e-14, atol=1e-14)
    # A lower-triangle entry (row 2, column 1): "input inconsistent", the old factor kept.
    assert _call(lib, pt, 11, [1, 2, 4, 5], [1, 1, 2, 3], [2.0, 1.0, 0.0, -1.0], iparm)[0] == -1
    # NaN in the values: a failed pivot (Ipopt treats -4 as singular).
    assert _call(lib, pt, 22, ia, ja, [2.0, float("nan"), 1.0, 0.0, -1.0], iparm)[0] == -4
    assert _call(lib, pt, -1, ia, ja, a, iparm)[0] == 0
    assert pt[0] is None
    assert _call(lib, pt, 33, ia, ja, a, iparm, b=[1.0, 2.0, 3.0])[0] == -1, "no factor after release"


@pytest.mark.parametrize("solver", ["mumps", "pardiso"])
def test_both_solvers_stay_selectable(solver: str) -> None:
    d = interlace.load(EXAMPLES / "twisted-truss.json")
    _, res = run_stages(d, stages=("I",), ipopt_options={"linear_solver": solver})
    assert res["I"].ipopt["status"] == 0


def test_the_default_is_ours_on_linux() -> None:
    import sys

    from interlace.stages import DEFAULT_IPOPT

    assert DEFAULT_IPOPT["linear_solver"] == ("pardiso" if sys.platform.startswith("linux") else "mumps")
    d = interlace.load(EXAMPLES / "twisted-truss.json")
    before = _core.pardiso_calls()[1]
    run_stages(d, stages=("I",))
    assert (_core.pardiso_calls()[1] > before) == sys.platform.startswith("linux")


def test_a_default_solver_ipopt_cannot_load_falls_back_to_mumps(monkeypatch: pytest.MonkeyPatch) -> None:
    """An Ipopt without the run-time loader refuses "pardiso" (status -12, as it refuses
    "ma27" here, where no HSL library is installed): the stage is solved with MUMPS, and
    MUMPS is the default from then on. A solver the caller chose is not replaced."""
    from interlace import stages
    from interlace.errors import DesignError

    monkeypatch.setitem(stages.DEFAULT_IPOPT, "linear_solver", "ma27")
    d = interlace.load(EXAMPLES / "twisted-truss.json")
    before = _core.pardiso_calls()
    _, res = run_stages(d, stages=("I",))
    assert res["I"].ipopt["status"] == 0
    assert stages.DEFAULT_IPOPT["linear_solver"] == "mumps"
    assert _core.pardiso_calls() == before  # MUMPS solved it
    with pytest.raises(DesignError) as e:
        run_stages(d, stages=("I",), ipopt_options={"linear_solver": "ma27"})
    # an argument error (exit 2), naming the solver asked for and the one that always works
    assert e.value.path == "ipopt_options.linear_solver"
    assert "'ma27' is not available" in str(e.value) and "linear_solver=mumps" in str(e.value)


def test_a_failed_search_direction_names_the_other_linear_solver() -> None:
    """IPOPT's status -3 (no search direction: the linear solver failed) says what to try,
    the other solver first."""
    from interlace import nlp
    from interlace.errors import SolveError

    outcome = nlp.Outcome(x=np.zeros(1), status=-3, message=nlp.STATUS_MESSAGES[-3], iterations=4,
                          mult_g=None, seconds=0.0, kernel_seconds=0.0, hessian_seconds=0.0,
                          evaluations=0, info={})
    with pytest.raises(SolveError) as e:
        nlp.raise_for_status(outcome, "III")
    assert e.value.status == -3 and "linear_solver=mumps" in str(e.value.hint)
