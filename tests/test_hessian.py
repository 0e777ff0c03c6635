"""The coloured finite-difference Hessian equals the column-by-column one."""

from __future__ import annotations

import numpy as np
import pytest

from interlace.hessian import LagrangianHessian
from interlace.stages import Assembly


def _posed(design, stage, seed, noise):
    """The system with stage's constraint rows, a perturbed point and random multipliers."""
    asm = Assembly(design)
    if stage == "I":
        asm.setup_stage_one()
    else:
        asm.setup_clamped(twist=True)
        asm.setup_stage_three()
    s = asm.system
    rng = np.random.default_rng(seed)
    x = asm.x + noise * rng.standard_normal(s.n_vars)
    return s, x, rng.standard_normal(s.n_constraints), 0.7


@pytest.mark.parametrize("stage", ["I", "III"])
def test_coloured_hessian_matches_dense_differences(crossing_pair, stage):
    s, x, lam, sigma = _posed(crossing_pair(edges=20), stage, 7, 0.02)
    hess = LagrangianHessian(s, [20, 20])
    assert hess.n_colors < s.n_vars / 4  # the colouring does save work
    rows, cols = hess.structure()
    assert np.all(rows >= cols)
    H = np.zeros((s.n_vars, s.n_vars))
    H[rows, cols] = hess.values(x, lam, sigma)
    H = H + np.tril(H, -1).T
    # dense reference: one central difference per column, no colouring
    ref = np.empty_like(H)
    h = 1e-6
    for j in range(s.n_vars):
        e = np.zeros(s.n_vars)
        e[j] = h
        ref[:, j] = (
            hess._lagrangian_gradient(x + e, lam, sigma) - hess._lagrangian_gradient(x - e, lam, sigma)
        ) / (2 * h)
    ref = 0.5 * (ref + ref.T)
    scale = np.abs(ref).max()
    assert np.abs(H - ref).max() < 1e-7 * scale
    # nothing outside the declared pattern
    mask = np.zeros_like(H, dtype=bool)
    mask[rows, cols] = mask[cols, rows] = True
    assert np.abs(ref[~mask]).max(initial=0.0) < 1e-9 * scale


@pytest.mark.parametrize("kind", ["stacked", "vertical", "proximity"])
@pytest.mark.parametrize("stage", ["I", "III"])
def test_exact_kernel_hessian_matches_the_finite_difference_oracle(crossing_pair, stage, kind):
    """The Rust Hessian through the handle against the coloured differences, at a
    point the sources are far from (turned by the stage solves, then perturbed)."""
    s, x, lam, sigma = _posed(crossing_pair(kind=kind, edges=20), stage, 3, 0.05)
    rows, cols = s.hessian_structure()
    assert np.all(rows >= cols)
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) == len(rows)
    H = np.zeros((s.n_vars, s.n_vars))
    np.add.at(H, (rows, cols), s.hessian_values(x, sigma, lam))
    H = H + np.tril(H, -1).T
    oracle = LagrangianHessian(s, [20, 20])
    R = np.zeros_like(H)
    orows, ocols = oracle.structure()
    R[orows, ocols] = oracle.values(x, lam, sigma)
    R = R + np.tril(R, -1).T
    scale = np.abs(R).max()
    assert np.abs(H - R).max() < 1e-6 * scale

    # The constraint part alone (σ = 0), and a wrong multiplier sign on one
    # nonlinear row (edge lengths come first; for stage III the last rows are the
    # coupling's) is seen.
    def dense(lam_: np.ndarray, exact: bool) -> np.ndarray:
        M = np.zeros_like(H)
        if exact:
            np.add.at(M, (rows, cols), s.hessian_values(x, 0.0, lam_))
        else:
            M[orows, ocols] = oracle.values(x, lam_, 0.0)
        return M + np.tril(M, -1).T

    R0 = dense(lam, False)
    assert np.abs(dense(lam, True) - R0).max() < 1e-6 * np.abs(R0).max()
    for row in [0, s.n_constraints - 1] if kind != "vertical" and stage == "III" else [0]:
        bad = lam.copy()
        bad[row] *= -1
        assert np.abs(dense(bad, True) - R0).max() > 1e-3 * np.abs(R0).max(), row


def test_hessian_values_reject_bad_input(crossing_pair):
    asm = Assembly(crossing_pair(edges=12))
    asm.setup_stage_one()
    s = asm.system
    with pytest.raises(ValueError, match="multipliers"):
        s.hessian_values(asm.x, 1.0, np.zeros(s.n_constraints + 1))
    with pytest.raises(ValueError, match="finite"):
        s.hessian_values(asm.x, float("nan"), np.zeros(s.n_constraints))
    with pytest.raises(ValueError):
        s.hessian_values(asm.x[:-1], 1.0, np.zeros(s.n_constraints))
