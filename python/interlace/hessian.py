"""The Hessian of the Lagrangian by finite differences of its exact gradient: the
test oracle for the kernel's exact Hessian (``RodSystem.hessian_values``), which the
stages use.

Central differences of the analytic gradient, one pair of gradient evaluations per
colour of a distance-2 colouring of the sparsity pattern, cost ~20–30 gradients.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

STEP = 1e-6  # m and rad; truncation ~h², round-off ~eps·|g|/h, both far below what Newton needs


class LagrangianHessian:
    """∇²(σ E + λᵀg) of a RodSystem with its current constraint rows, lower triangle."""

    def __init__(self, system, rods_edges: list[int]):
        self.s = system
        n = system.n_vars
        self.jrows, self.jcols = (np.asarray(a, dtype=np.int64) for a in system.jacobian_structure())
        r, c = self._energy_pattern(rods_edges)
        # A constraint row couples every pair of its columns.
        cr, cc = [], []
        order = np.argsort(self.jrows, kind="stable")
        rows_sorted, cols_sorted = self.jrows[order], self.jcols[order]
        bounds = np.flatnonzero(np.diff(rows_sorted)) + 1
        for cols in np.split(cols_sorted, bounds):
            if len(cols) > 1:
                a, b = np.meshgrid(cols, cols)
                cr.append(a.ravel())
                cc.append(b.ravel())
        if cr:
            r = np.concatenate([r, *cr])
            c = np.concatenate([c, *cc])
        pattern = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n)).tocsr()
        pattern = ((pattern + pattern.T) > 0).astype(np.int8).tocsr()
        self.colors = distance2_coloring(pattern)
        self.n_colors = int(self.colors.max()) + 1 if n else 0
        coo = sp.tril(pattern).tocoo()
        self.rows = coo.row.astype(np.int64)
        self.cols = coo.col.astype(np.int64)

    def _energy_pattern(self, rods_edges):
        s = self.s
        rr, cc = [], []
        for k, n in enumerate(rods_edges):
            # node j = (x_j, y_j, z_j, θ_j); energies couple nodes at most 2 apart.
            nodes = []
            for j in range(n + 1):
                p = s.position_index(k, j)
                v = [p, p + 1, p + 2]
                if j < n:
                    v.append(s.theta_index(k, j))
                nodes.append(v)
            for j in range(n + 1):
                near = [i for jj in range(max(0, j - 2), min(n, j + 2) + 1) for i in nodes[jj]]
                a, b = np.meshgrid(nodes[j], near)
                rr.append(a.ravel())
                cc.append(b.ravel())
        return np.concatenate(rr), np.concatenate(cc)

    def structure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.rows, self.cols

    def _lagrangian_gradient(self, x, lagrange, obj_factor):
        g = obj_factor * self.s.gradient(x)
        if len(lagrange):
            jac = self.s.jacobian(x)
            g += np.bincount(self.jcols, weights=jac * lagrange[self.jrows], minlength=len(x))
        return g

    def values(self, x, lagrange, obj_factor) -> np.ndarray:
        lagrange = np.asarray(lagrange, dtype=float)
        return colored_differences(
            lambda y: self._lagrangian_gradient(y, lagrange, obj_factor), x, self.colors, self.rows, self.cols
        )


def colored_differences(gradient, x, colors, rows, cols) -> np.ndarray:
    """Hessian entries (rows, cols) of ``gradient`` at x by central differences, one pair
    of gradients per colour; H and Hᵀ averaged."""
    n_colors = int(colors.max()) + 1 if len(colors) else 0
    diffs = np.empty((n_colors, len(x)))
    for c in range(n_colors):
        d = np.where(colors == c, STEP, 0.0)
        diffs[c] = gradient(x + d) - gradient(x - d)
    diffs /= 2 * STEP
    # H[r, c] is the r-th entry of the difference along c's colour.
    return 0.5 * (diffs[colors[cols], rows] + diffs[colors[rows], cols])


def distance2_coloring(pattern: sp.csr_matrix) -> np.ndarray:
    """Greedy colouring in which columns sharing a row never share a colour."""
    n = pattern.shape[0]
    conflict = (pattern @ pattern).tocsr()
    colors = np.full(n, -1, dtype=np.int64)
    indptr, indices = conflict.indptr, conflict.indices
    for i in range(n):
        used = colors[indices[indptr[i] : indptr[i + 1]]]
        used = used[used >= 0]
        if len(used) == 0:
            colors[i] = 0
            continue
        taken = np.zeros(used.max() + 2, dtype=bool)
        taken[used] = True
        colors[i] = int(np.argmin(taken))
    return colors
