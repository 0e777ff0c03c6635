"""The basket weave of tests/woven.py off its default 30 edges. At 20 and 45 edges
Stage III leaves strips through each other's whole width at their couplings, where the
contour length does not change under a relative translation (the contour push alone
held 28 crossing pairs for 2000 steps); the order push parts them in the couplings'
order (crates/shell/src/contact/order_push.rs)."""

from __future__ import annotations

import pytest
from test_woven import check_woven
from woven import basket, basket_weave

import interlace


@pytest.mark.parametrize("edges", [20, 45])
def test_basket_weave_at_other_edge_counts(edges):
    d = basket_weave(edges)
    check_woven(d, interlace.solve(d))


@pytest.mark.parametrize("edges", [16, 20])
def test_basket_weave_with_its_handles_at_the_plan_crossings(edges):
    """At 16 edges (rod edges 0.375 m) the shell mesh's centreline, which rounds the rod's
    vertices, sits 24 mm nearer the under panel than the rod does at two couplings. The
    couplings held that meshed offset, 6 mm where the faces need 10 mm, and the run failed
    with those faces 4.6 mm inside their gap; they now hold the rod's 30 mm offset."""
    d = basket(edges=edges, handles="plan")
    check_woven(d, interlace.solve(d))


@pytest.mark.parametrize("handles", ["closest", "plan"])
def test_a_coarse_basket_whose_mesh_flipped_an_order_ends_at_rest(handles):
    """At 12 edges (0.5 m rod edges against a 0.03 m offset) the shell mesh's centreline,
    which rounds the rod's vertices, puts the coupled points of two overlaps 13-19 mm the
    wrong way round. The couplings held that, so the run once ended "at rest" with those
    orders flipped; then it failed before the relaxation, naming them. The mesh now
    starts with every coupled point snapped onto the rod's (shell.snap_to_rod_points)."""
    d = basket(edges=12, handles=handles)
    check_woven(d, interlace.solve(d))
