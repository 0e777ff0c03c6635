"""Near variants of the case studies through ``interlace.solve``: each case study at
0.5x, 0.75x, 1.5x, 2x its edges and at 0.8x, 1.6x its overlaps' offsets. Prints one
row per variant: pass/fail, the stage that failed, wall time, rod and shell energy,
the shell's residual against its tolerance, min_clearance, and whether every overlap
order is kept.

    .venv/bin/python benchmarks/variants.py [--wide] [--json out.json] [filters ...]

``--wide`` runs instead a family none of the tests was tuned on: each case study at
0.6x, 0.9x, 1.25x, 1.75x its edges and 0.9x, 1.2x, 1.4x, 2x its offsets, and woven
designs built in tests/woven.py (the 3 x 3 basket weave at 10-80 edges, with its
handles at the plan crossings at 10-30 edges, at other offsets, widths and thicknesses,
2 x 2, 4 x 4 and 5 x 5 baskets, braids 0.24 m apart at 25 edges and 0.25 m apart, braids with 4, 5 and 6 inversions,
a triaxial weave of nine strips and stars of four and six chords that all cross).

``filters`` keep the variants whose label contains one of them, e.g. ``gridshell``
or ``pentafoil-offsets``. The variants run one after the other in this process.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))
sys.path.insert(1, str(ROOT / "tests"))

import interlace  # noqa: E402
from interlace.design import Design, validate  # noqa: E402
from interlace.errors import SolveError  # noqa: E402

EXAMPLES = ROOT / "examples"
EDGES = {"trefoil": 60, "pentafoil": 60, "gridshell": 50, "twisted-truss": 40}
EDGE_FACTORS = (0.5, 0.75, 1.5, 2.0)
OFFSET_FACTORS = (0.8, 1.6)
WIDE_EDGE_FACTORS = (0.6, 0.9, 1.25, 1.75)
WIDE_OFFSET_FACTORS = (0.9, 1.2, 1.4, 2.0)


def variant(name: str, kind: str, factor: float) -> Design:
    """Case study ``name`` with its edges (``kind="edges"``) or every overlap's offset
    (``kind="offsets"``) scaled by ``factor``."""
    d = interlace.load(EXAMPLES / f"{name}.json")
    if kind == "edges":
        d = d.with_edges(round(EDGES[name] * factor))
    else:
        for j, o in enumerate(d.overlaps):
            d = d.with_overlap(j, offset=o.offset * factor)
    return validate(d)


def variants(wide: bool = False) -> list[tuple[str, Callable[[], Design]]]:
    edges, offsets = (WIDE_EDGE_FACTORS, WIDE_OFFSET_FACTORS) if wide else (EDGE_FACTORS, OFFSET_FACTORS)
    out: list[tuple[str, Callable[[], Design]]] = []
    for name in EDGES:
        out += [(f"{name}-edges-{round(EDGES[name] * f)}", partial(variant, name, "edges", f)) for f in edges]
        out += [(f"{name}-offsets-x{f:g}", partial(variant, name, "offsets", f)) for f in offsets]
    if wide:
        out += woven_variants()
    return out


def woven_variants() -> list[tuple[str, Callable[[], Design]]]:
    import woven  # tests/woven.py: its handles come from the designs' own Stage II

    out: list[tuple[str, Callable[[], Design]]] = [
        (f"basket-edges-{e}", partial(woven.basket_weave, e)) for e in (10, 12, 16, 20, 24, 36, 45, 60, 80)
    ]
    out += [(f"basket-plan-edges-{e}", partial(woven.basket, edges=e, handles="plan")) for e in (10, 12, 16, 20, 30)]
    out += [
        ("basket-offset-0.02", partial(woven.basket, offset=0.02)),
        ("basket-offset-0.05", partial(woven.basket, offset=0.05)),
        ("basket-width-0.3", partial(woven.basket, width=0.3)),
        ("basket-thickness-0.02", partial(woven.basket, thickness=0.02, offset=0.04)),
        ("basket-2x2", partial(woven.basket, n=2, spacing=1.2)),
        ("basket-4x4", partial(woven.basket, n=4, spacing=0.8)),
        ("basket-5x5", partial(woven.basket, n=5, spacing=0.7)),
        ("basket-offset-0.015", partial(woven.basket, offset=0.015)),
        ("braid-0.24-edges-25", partial(woven.braided_strips, 25, 0.24)),
        ("braid-0.25", partial(woven.braided_strips, 40, 0.25)),
        ("braid-4-inversions", partial(woven.braided_strips, 45, 0.22, 4)),
        ("braid-5-inversions", partial(woven.braided_strips, 50, 0.23, 5)),
        ("braid-6-inversions", partial(woven.braided_strips, 60, 0.24, 6)),
        ("triaxial-weave", partial(woven.triaxial_weave)),
        ("triaxial-weave-edges-20", partial(woven.triaxial_weave, edges=20)),
        ("triaxial-weave-edges-25", partial(woven.triaxial_weave, edges=25)),
        ("triaxial-weave-shift-0.3", partial(woven.triaxial_weave, shift=0.3)),
        ("star-4", partial(woven.star, 4)),
        ("star-4-first", partial(woven.star, 4, orders="first")),
        ("star-6", partial(woven.star, 6)),
        ("star-6-edges-35", partial(woven.star, 6, 35)),
        ("star-6-edges-80", partial(woven.star, 6, 80)),
    ]
    return out


def run(label: str, make: Callable[[], Design]) -> dict[str, Any]:
    d = make()
    t = time.perf_counter()
    row: dict[str, Any] = {"variant": label}
    try:
        res = interlace.solve(d)
    except SolveError as e:
        row.update(ok=False, failed=e.stage, message=str(e)[:300], seconds=time.perf_counter() - t)
        return row
    row["seconds"] = time.perf_counter() - t
    sh: dict[str, Any] = dict(res.shell or {})
    energy = sh.get("energy") or {}
    order = all(o["order_ok"] for o in sh.get("overlaps", [])) and all(
        o["order_ok"] for o in res.stages["III"].overlaps
    )
    ran = bool(sh.get("ran"))
    at_rest = (not ran) or (sh.get("at_rest") and sh["residual"] <= sh["residual_tolerance"])
    row.update(
        ok=bool(sh.get("intersections", 1) == 0 and sh.get("min_clearance", -1) > 0 and order and at_rest),
        failed=None,
        shell_ran=ran,
        steps=sh.get("steps", 0),
        shell_seconds=res.timings.get("shell", 0.0),
        static_iterations=(sh.get("static") or {}).get("iterations"),
        rod_energy=float(res.stages["III"].energy["total"]),
        shell_energy=energy.get("total"),
        residual=sh.get("residual"),
        tolerance=sh.get("residual_tolerance"),
        residual_before=sh.get("residual_before"),
        min_clearance=sh.get("min_clearance"),
        orders_kept=order,
    )
    return row


def fmt(row: dict[str, Any]) -> str:
    def g(v: Any, f: str) -> str:
        return "–" if v is None else format(v, f)

    if row["failed"]:
        return f"| {row['variant']} | fail ({row['failed']}) | {row['seconds']:.0f} | {row['message']} |"
    rest = "–" if not row["shell_ran"] else f"{g(row['residual'], '.2g')} / {g(row['tolerance'], '.2g')}"
    return (
        f"| {row['variant']} | {'pass' if row['ok'] else 'FAIL'} | {row['seconds']:.0f} "
        f"| {row['steps']} steps, {g(row['static_iterations'], 'd')} it, {row['shell_seconds']:.0f} s "
        f"| {row['rod_energy']:.0f} | {g(row['shell_energy'], '.0f')} | {rest} "
        f"| {1e3 * row['min_clearance']:.2f} | {'yes' if row['orders_kept'] else 'NO'} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    ap.add_argument("--wide", action="store_true", help="the wider family (see the module docstring)")
    ap.add_argument("filters", nargs="*")
    args = ap.parse_args()
    rows = []
    print(
        "| variant | result | wall s | shell stage | rod J | shell J | residual / tol. N "
        "| min clearance mm | orders |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for label, make in variants(args.wide):
        if args.filters and not any(f in label for f in args.filters):
            continue
        row = run(label, make)
        rows.append(row)
        print(fmt(row), flush=True)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
    failed = [r["variant"] for r in rows if not r["ok"]]
    print(f"{len(rows) - len(failed)} of {len(rows)} pass" + (f"; failing: {', '.join(failed)}" if failed else ""))


if __name__ == "__main__":
    main()
