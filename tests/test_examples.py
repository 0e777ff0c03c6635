"""The shipped examples run end to end and keep their physics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import pinned_elastica

import interlace

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def fig2_zero():
    d = interlace.load(EXAMPLES / "fig2-zero-twist.json")
    return d, interlace.solve(d, stages=("I", "II"))


def test_fig2_zero_twist_family_matches_the_analytic_elastica(fig2_zero):
    d, res = fig2_zero
    lengths = [p.length for p in d.panels]
    assert min(lengths) == 6.5 and max(lengths) == 16.0
    for p, st in zip(d.panels, res.stages["I"].panels, strict=True):
        b22 = p.material.E * p.width * p.thickness**3 / 12
        ref = pinned_elastica(p.length, p.span, b22)
        assert st.vertices[:, 2].max() == pytest.approx(ref["height"], rel=5e-3), p.name
    # heights grow with length through the family
    heights = [st.vertices[:, 2].max() for st in res.stages["II"].panels]
    assert all(a < b for a, b in zip(heights, heights[1:], strict=False))


def test_fig2_single_end_twist_turns_only_the_end():
    from interlace.stages import run_stages

    d = interlace.load(EXAMPLES / "fig2-single-end-twist.json")
    asm, res = run_stages(d, stages=("I", "II"))
    st = res["II"]
    for k, (p, s) in enumerate(zip(d.panels, st.panels, strict=True)):
        assert p.twist_deg[0] == 0
        # the clamp frames (second order, at the end vertices) are turned exactly
        for end, tw in (("start", 0.0), ("end", p.twist_deg[1])):
            c = asm.clamps[k, end]
            m1 = math.cos(c.angle) * c.director + math.sin(c.angle) * np.cross(c.tangent, c.director)
            got = math.atan2(np.cross(p.n0, m1) @ c.tangent, p.n0 @ m1)
            assert got == pytest.approx(math.radians(tw), abs=1e-9)
        # the free end edges follow them
        t = s.vertices[-1] - s.vertices[-2]
        t /= np.linalg.norm(t)
        got = math.atan2(np.cross(p.n0, s.m1[-1]) @ t, p.n0 @ s.m1[-1])
        assert got == pytest.approx(math.radians(p.twist_deg[1]), abs=math.radians(4.0))
        assert s.m1[0] @ p.n0 == pytest.approx(1.0, abs=1e-3)
    # more twist, more twist energy
    energies = [s.energy["twist"] for s in st.panels]
    assert all(a < b for a, b in zip(energies, energies[1:], strict=False))


def test_fig2_symmetric_twist_is_mirror_symmetric():
    d = interlace.load(EXAMPLES / "fig2-symmetric-twist.json")
    st = interlace.solve(d, stages=("I", "II")).stages["II"]
    for p, s in zip(d.panels, st.panels, strict=True):
        v = s.vertices - p.start
        mirrored = v[::-1] * [-1, 1, 1] + [p.span, 0, 0]
        assert np.allclose(v, mirrored, atol=1e-6), p.name
