"""Near variants of the case studies through ``interlace.solve``: each case study at
0.5x, 0.75x, 1.5x, 2x its edges and at 0.8x, 1.6x its overlaps' offsets. Prints one
row per variant: pass/fail, the stage that failed, wall time, rod and shell energy,
the shell's residual against its tolerance, min_clearance, and whether every overlap
order is kept.

    .venv/bin/python benchmarks/variants.py [--json out.json] [filters ...]

``filters`` keep the variants whose label contains one of them, e.g. ``gridshell``
or ``pentafoil-offsets``. The variants run one after the other in this process.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

import interlace  # noqa: E402
from interlace.design import Design, validate  # noqa: E402
from interlace.errors import SolveError  # noqa: E402

EXAMPLES = ROOT / "examples"
EDGES = {"trefoil": 60, "pentafoil": 60, "gridshell": 50, "twisted-truss": 40}
EDGE_FACTORS = (0.5, 0.75, 1.5, 2.0)
OFFSET_FACTORS = (0.8, 1.6)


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


def variants() -> list[tuple[str, str, str, float]]:
    out = []
    for name in EDGES:
        out += [(f"{name}-edges-{round(EDGES[name] * f)}", name, "edges", f) for f in EDGE_FACTORS]
        out += [(f"{name}-offsets-x{f:g}", name, "offsets", f) for f in OFFSET_FACTORS]
    return out


def run(label: str, name: str, kind: str, factor: float) -> dict[str, Any]:
    d = variant(name, kind, factor)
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
    ap.add_argument("filters", nargs="*")
    args = ap.parse_args()
    rows = []
    print(
        "| variant | result | wall s | shell stage | rod J | shell J | residual / tol. N "
        "| min clearance mm | orders |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for label, name, kind, factor in variants():
        if args.filters and not any(f in label for f in args.filters):
            continue
        row = run(label, name, kind, factor)
        rows.append(row)
        print(fmt(row), flush=True)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
    failed = [r["variant"] for r in rows if not r["ok"]]
    print(f"{len(rows) - len(failed)} of {len(rows)} pass" + (f"; failing: {', '.join(failed)}" if failed else ""))


if __name__ == "__main__":
    main()
