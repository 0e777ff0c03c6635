"""Issue 15 class 6: a design in site coordinates solves like the same design at the
origin. The stages run about the supports' centroid, so translating a design changes
the energies by round-off only; a rotation about the vertical changes them by no more
than the solver's tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest

import interlace
from interlace.design import from_dict

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def pair(shift=(0.0, 0.0, 0.0), angle_deg=0.0, gravity=False):
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))

    def at(p):
        x, y, z = p
        return [c * x - s * y + shift[0], s * x + c * y + shift[1], z + shift[2]]

    return from_dict(
        {
            "gravity": gravity,
            "panels": [
                {"name": "A", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": at((0, 0, 0)),
                 "end": at((6, 0, 0)), "edges": 16, "twist_deg": [20, -10]},
                {"name": "B", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": at((3, -3, 0)),
                 "end": at((3, 3, 0)), "edges": 16, "twist_deg": [-20, -10]},
            ],
            "overlaps": [{"over": "A", "under": "B", "handle": at((3, 0, 2.3)), "offset": 0.2}],
        }
    )


@pytest.fixture(scope="module")
def at_origin():
    return {g: interlace.solve(pair(gravity=g), shell="never") for g in (False, True)}


SHIFTS = [(1e5, 0, 0), (5e5, 5.4e6, 0), (-3e6, 2e6, 350.0), (1e7, 1e7, 0)]


@pytest.mark.parametrize("gravity", [False, True], ids=["no gravity", "gravity"])
@pytest.mark.parametrize("shift", SHIFTS, ids=[str(s) for s in SHIFTS])
def test_translation_changes_no_energy(at_origin, shift, gravity):
    ref = at_origin[gravity]
    moved = interlace.solve(pair(shift, gravity=gravity), shell="never")
    for stage in ("I", "II", "III"):
        e0, e1 = ref.stages[stage].energy["total"], moved.stages[stage].energy["total"]
        assert e1 == pytest.approx(e0, rel=1e-9, abs=1e-9)
    # the result is in the design's own coordinates
    for p0, p1 in zip(ref.final.panels, moved.final.panels, strict=True):
        assert np.allclose(p1.vertices - np.asarray(shift), p0.vertices, atol=1e-6 * max(1.0, max(map(abs, shift))) * 1e-3)
    r0, r1 = ref.final.reactions, moved.final.reactions
    assert np.allclose(r1[0]["start"]["force"], r0[0]["start"]["force"], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("angle", [37.0, 90.0, 200.0])
def test_rotation_about_the_vertical_changes_no_energy(at_origin, angle):
    ref = at_origin[False]
    turned = interlace.solve(pair((5e5, 5.4e6, 0), angle_deg=angle), shell="never")
    for stage in ("I", "II", "III"):
        assert turned.stages[stage].energy["total"] == pytest.approx(ref.stages[stage].energy["total"], rel=1e-6)


def test_the_centroid_frame_is_used():
    from interlace.pipeline import local_frame

    local, c = local_frame(pair((5e5, 5.4e6, 0)))
    assert np.allclose(c, [5e5 + 3, 5.4e6, 0])
    pts = np.array([v for p in local.panels for v in (p.start, p.end)])
    assert np.allclose(pts.mean(axis=0), 0, atol=1e-9)
