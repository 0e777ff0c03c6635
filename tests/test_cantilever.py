"""A cantilever strip under its own weight: rod model, shell model and beam theory
w = qℓ⁴/(8EI) agree — a cross-check between the two kernels on a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from interlace import _core, nlp
from interlace import shell as S
from interlace.hessian import LagrangianHessian

E, NU, RHO, G = 8.0e9, 0.3, 500.0, 9.81
L, W, T = 0.6, 0.1, 0.02
Q = RHO * G * W * T  # N/m
EI = E * W * T**3 / 12


class _Problem:
    def __init__(self, s, hess):
        self.s, self.h = s, hess
        self.rows, self.cols = s.jacobian_structure()

    def objective(self, x):
        return self.s.energy(x)

    def gradient(self, x):
        return self.s.gradient(x)

    def constraints(self, x):
        return self.s.constraints(x)

    def jacobianstructure(self):
        return self.rows, self.cols

    def jacobian(self, x):
        return self.s.jacobian(x)

    def hessianstructure(self):
        return self.h.structure()

    def hessian(self, x, lam, sigma):
        return self.h.values(x, lam, sigma)


def rod_tip(x0: float, edges: int = 40) -> float:
    """Tip deflection of a rod from x0 to L clamped by its first edge (vertices 0, 1, θ0)."""
    s = _core.RodSystem()
    pos = np.zeros((edges + 1, 3))
    pos[:, 0] = np.linspace(x0, L, edges + 1)
    h = (L - x0) / edges
    loads = np.zeros((edges + 1, 3))
    loads[:, 2] = -Q * h
    loads[[0, -1], 2] = -Q * h / 2
    b11, b22, beta, _ = _core.section_stiffness(E, NU, W, T)
    # panel normal m2 = t × m1 must be vertical for weak-axis bending: m1 = y
    s.add_rod(
        pos,
        np.zeros(edges),
        np.tile([0.0, 1.0, 0.0], (edges, 1)),
        np.full(edges, h),
        b11,
        b22,
        beta,
        vertex_loads=loads,
    )
    s.add_edge_lengths(0, 0, edges)
    x = s.initial_x()
    lb, ub = np.full(len(x), -np.inf), np.full(len(x), np.inf)
    fixed = [*range(0, 6), s.theta_index(0, 0)]
    lb[fixed] = ub[fixed] = x[fixed]
    opts = {
        "print_level": 0,
        "sb": "yes",
        "tol": 1e-10,
        "hessian_approximation": "exact",
        "obj_scaling_factor": L**2 / EI,
    }
    zeros = np.zeros(s.n_constraints)
    out = nlp.solve(_Problem(s, LagrangianHessian(s, [edges])), x, lb, ub, zeros, zeros, opts)
    assert out.status in (0, 1), out.message
    xs = out.x
    return -xs[s.position_index(0, edges) + 2]


@pytest.fixture(scope="module")
def shell_tip():
    x = np.c_[np.linspace(0, L, 21), np.zeros(21), np.zeros(21)]
    m1 = np.tile([0.0, 1.0, 0.0], (20, 1))
    mesh = S.build_mesh([S.StripPanel(x, m1, W)])
    h = mesh.panel(0)["strip"]["edge_length"]
    rest = mesh.rest_vertices
    clamp = np.flatnonzero(rest[:, 0] <= h + 1e-12)
    res = S.relax(
        mesh,
        S.ShellMaterial(E, NU, T, RHO),
        fix_supports=False,
        fixed=clamp,
        gravity=(0, 0, -G),
        contact=False,
        residual_tolerance=1e-4 * Q * h,
        displacement_tolerance=1e-12,
        mass_update_interval=0,
        max_steps=400000,
    )
    tip = res.centrelines[0][-1]
    # the shell's clamp acts at 3h/4, the mean of the zigzag of its last fixed vertices
    return -tip[2], 0.75 * h


def test_rod_cantilever_matches_beam_theory():
    tip = rod_tip(0.0)
    # the clamped first edge holds the tangent at its midpoint: the free span is L − h/2
    h = L / 40
    assert tip == pytest.approx(Q * (L - h / 2) ** 4 / (8 * EI), rel=0.005)


def test_shell_cantilever_matches_beam_theory_and_the_rod(shell_tip):
    tip, clamp = shell_tip
    assert tip == pytest.approx(Q * (L - clamp) ** 4 / (8 * EI), rel=0.05)
    # the same free span for the rod: the midpoint of its clamped edge at the shell's clamp
    x0 = (clamp - L / 80) / (1 - 1 / 80)
    rod = rod_tip(x0, edges=40)
    assert tip == pytest.approx(rod, rel=0.05)
