"""The coloured finite-difference Hessian equals the column-by-column one."""

from __future__ import annotations

import numpy as np
import pytest

from interlace.hessian import LagrangianHessian
from interlace.stages import Assembly


@pytest.mark.parametrize("stage", ["I", "III"])
def test_coloured_hessian_matches_dense_differences(crossing_pair, stage):
    asm = Assembly(crossing_pair(edges=20))
    if stage == "I":
        asm.setup_stage_one()
    else:
        asm.setup_clamped(twist=True)
        asm.setup_stage_three()
    s = asm.system
    rng = np.random.default_rng(7)
    x = asm.x + 0.02 * rng.standard_normal(s.n_vars)
    lam = rng.standard_normal(s.n_constraints)
    sigma = 0.7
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
