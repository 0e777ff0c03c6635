"""Second-order convergence of the clamped rod stages.

* The clamped–clamped planar elastica (horizontal clamps, 10 m over 6 m) against the
  elliptic-integral solution: the first clamped mode is four quarter waves of the
  pinned elastica of the same length and span scaled by ½ (inflection points at L/4
  and 3L/4), so its height is the pinned height H, its thrust 4P (P the pinned thrust)
  and its end moment 2PH = 8 B k K(k)/L.
* Stage II of a twisted panel (10 m over 6 m, 0.24 × 0.015 m, ends turned 30° and 60°):
  the observed order of the energy and its distance from the Richardson limit.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import pytest
from conftest import design, panel, pinned_elastica

from interlace.stages import Assembly, ipopt_solve, twist_continuation

B22 = 8.0e9 * 0.24 * 0.015**3 / 12  # weak-axis EI of the paper's panel
EDGES = (20, 40, 80, 160, 320)
TOL = {"tol": 1e-11, "acceptable_tol": 1e-9}
TWIST_TOL = {"tol": 1e-10}


@cache
def clamped_elastica(edges: int) -> dict[str, float]:
    """Height, thrust and end moment of the clamped–clamped elastica with ``edges``."""
    d = design([panel("P", 10.0, (0, 0, 0), (6, 0, 0), edges)])
    asm = Assembly(d)
    ipopt_solve(asm, "I", *asm.setup_stage_one(), TOL, None)
    x_axis = np.array([1.0, 0.0, 0.0])
    lb, ub = asm.setup_clamped(twist=True, tangents={0: (x_axis, x_axis)})
    st = twist_continuation(asm, lb, ub, TOL, None)
    v = st.panels[0].vertices
    r = st.reactions[0]["start"]
    return {
        "height": float(v[:, 2].max()),
        "thrust": float(r["force"][0]),
        "moment": float(abs(r["moment"][1])),
        "max_violation": st.max_constraint_violation,
        "y_spread": float(np.ptp(v[:, 1])),
    }


def clamped_reference() -> dict[str, float]:
    ref = pinned_elastica(10.0, 6.0, B22)
    return {"height": ref["height"], "thrust": 4 * ref["thrust"], "moment": 2 * ref["thrust"] * ref["height"]}


def orders(errors: list[float]) -> list[float]:
    return [math.log2(abs(a / b)) for a, b in zip(errors, errors[1:], strict=False)]


def test_clamped_reference_is_self_consistent() -> None:
    """2PH equals B·κ at the clamp from the elliptic integrals (8BkK/L)."""
    from scipy.special import ellipk

    ref = pinned_elastica(10.0, 6.0, B22)
    m = 8 * B22 * ref["k"] * ellipk(ref["k"] ** 2) / 10.0
    assert 2 * ref["thrust"] * ref["height"] == pytest.approx(m, rel=1e-12)


@pytest.mark.parametrize("quantity", ["height", "thrust", "moment"])
def test_clamped_elastica_converges_at_second_order(quantity: str) -> None:
    ref = clamped_reference()[quantity]
    got = [clamped_elastica(n) for n in EDGES]
    for g in got:
        assert g["max_violation"] < 1e-9
        assert g["y_spread"] < 1e-9  # stays planar
    errors = [g[quantity] - ref for g in got]
    p = orders(errors)
    # 20 → 40 edges is still pre-asymptotic for the thrust (1.88); 40 … 320 is the claim.
    assert min(p[1:]) >= 1.9, (quantity, errors, p)
    assert p[0] >= 1.8, (quantity, errors, p)
    assert abs(errors[1]) < 0.01 * abs(ref), (quantity, errors)  # 1 % at 40 edges


def test_first_order_clamps_would_fail() -> None:
    """The check can fail: the old clamp (the whole end edge fixed, horizontal) gives
    errors of first order (height −0.137 … −0.0073 m at 20 … 320 edges)."""
    ref = clamped_reference()["height"]
    errors = []
    for n in (40, 80):
        d = design([panel("P", 10.0, (0, 0, 0), (6, 0, 0), n)])
        asm = Assembly(d)
        ipopt_solve(asm, "I", *asm.setup_stage_one(), TOL, None)
        lb, ub = asm.setup_clamped(twist=True, tangents={0: (np.array([1.0, 0, 0]),) * 2})
        s = asm.system
        s.clear_clamps()
        s.clear_constraints()
        s.add_edge_lengths(0, 1, n - 1)
        # Fix the end edges horizontal instead: vertex 1 at h along x, vertex n−1 likewise.
        h = 10.0 / n
        x = asm.x.copy()
        for v, at in ((1, [h, 0.0, 0.0]), (n - 1, [6.0 - h, 0.0, 0.0])):
            i = asm.position_vars(0, v)
            x[i] = lb[i] = ub[i] = at
        th = [s.theta_index(0, 0), s.theta_index(0, n - 1)]
        lb[th], ub[th] = x[th], x[th]
        asm.x = x
        st = ipopt_solve(asm, "x", lb, ub, TOL, None)
        errors.append(float(st.panels[0].vertices[:, 2].max()) - ref)
    assert orders(errors)[0] < 1.3, errors


def twisted_stage_two(edges: int) -> dict[str, Any]:
    d = design([panel("P", 10.0, (0, 0, 0), (6, 0, 0), edges, (30.0, 60.0))])
    asm = Assembly(d)
    ipopt_solve(asm, "I", *asm.setup_stage_one(), TWIST_TOL, None)
    st = twist_continuation(asm, *asm.setup_clamped(twist=True), TWIST_TOL, None)
    return {"energy": st.energy["total"], "bend": st.energy["bend"], "twist": st.energy["twist"]}


@cache
def twisted_energies() -> list[float]:
    return [twisted_stage_two(n)["energy"] for n in EDGES]


def test_twisted_strip_converges_at_second_order() -> None:
    """Stage II of the twisted panel with the second-order clamps and the bending in one
    material frame per vertex: 1.23 / 0.30 / 0.075 / 0.019 / 0.0047 % above the
    Richardson limit at 20 … 320 edges, order 2.03 → 2.00 (issue 11: order ≥ 1.9, within
    1 % at 40 edges). Bergou's per-edge material curvatures gave 16.8 / 5.2 / 1.4 / 0.37 /
    0.09 %, order 1.69 → 1.99 (the strong-axis artefact, docs/rod-accuracy.md)."""
    e = twisted_energies()
    diffs = [a - b for a, b in zip(e, e[1:], strict=False)]
    assert all(d > 0 for d in diffs), e  # from above, monotonically
    p = orders(diffs)
    assert min(p[1:]) >= 1.9 and p[0] >= 1.8, (e, p)  # the pairs from 40 edges on
    # Richardson limit from the two finest, at the observed order
    limit = e[-1] - diffs[-1] / (2 ** p[-1] - 1)
    assert limit == pytest.approx(433.79, rel=2e-4)  # the per-edge curvatures' limit too
    rel = [(v - limit) / limit for v in e]
    assert rel[1] <= 0.01, rel  # within 1 % at 40 edges
    assert min(orders(rel[:-1])) >= 1.9, rel
