"""The basket weave of tests/woven.py off its default 30 edges. At 20 and 45 edges
Stage III leaves strips through each other's whole width at their couplings, where the
contour length does not change under a relative translation (the contour push alone
held 28 crossing pairs for 2000 steps); the order push parts them in the couplings'
order (crates/shell/src/contact/order_push.rs)."""

from __future__ import annotations

import pytest
from test_woven import check_woven
from woven import basket_weave

import interlace


@pytest.mark.parametrize("edges", [20, 45])
def test_basket_weave_at_other_edge_counts(edges):
    d = basket_weave(edges)
    check_woven(d, interlace.solve(d))
