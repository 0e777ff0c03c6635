"""Prints the README's accuracy tables, each computed by the functions its test uses.

    .venv/bin/python benchmarks/accuracy.py            # all tables (~3 min)
    .venv/bin/python benchmarks/accuracy.py pinned clamped twisted

Tables: ``pinned`` Stage I against the analytic pinned elastica (tests/test_stages.py),
``clamped`` the clamped–clamped elastica and ``twisted`` Stage II of a twisted strip
(tests/test_rod_convergence.py), ``resolution`` Stage III of the case studies across edge
counts (tests/test_rod_resolution.py), ``calibration`` the shell energy of each Stage III
rod shape against the plate reference (tests/test_shell_mesh.py).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))
sys.path.insert(0, str(ROOT / "tests"))

EDGES = (20, 40, 80, 160, 320)


def _orders(errors: list[float]) -> str:
    return ", ".join(f"{math.log2(abs(a / b)):.2f}" for a, b in zip(errors, errors[1:], strict=False))


def _row(name: str, errors: list[float], fmt: str = "{:.2e}") -> str:
    return f"| {name} | " + " | ".join(fmt.format(e) for e in errors) + f" | {_orders(errors)} |"


def _header(first: str) -> None:
    print(f"| {first} | " + " | ".join(str(n) for n in EDGES) + " | observed order |")
    print("|---" * (len(EDGES) + 2) + "|")


def pinned() -> None:
    from conftest import pinned_elastica
    from test_stages import B22, measured, stage_one

    print("Stage I, pinned elastica 10 m over 6 m, error against the elliptic-integral solution")
    ref = pinned_elastica(10.0, 6.0, B22)
    got = [measured(stage_one(10.0, 6.0, n), 6.0) for n in EDGES]
    _header("quantity")
    print(_row("height (m)", [g["height"] - ref["height"] for g in got]))
    print(_row("end angle (rad)", [g["end_angle"] - ref["end_angle"] for g in got]))
    print(_row("thrust / P − 1", [g["thrust"] / ref["thrust"] - 1 for g in got]))


def clamped() -> None:
    from test_rod_convergence import clamped_elastica, clamped_reference

    print("Stage II, clamped–clamped elastica 10 m over 6 m, horizontal clamps, error")
    ref = clamped_reference()
    got = [clamped_elastica(n) for n in EDGES]
    _header("quantity")
    print(_row("height (m)", [g["height"] - ref["height"] for g in got]))
    print(_row("thrust / 4P − 1", [g["thrust"] / ref["thrust"] - 1 for g in got]))
    print(_row("end moment / M − 1", [g["moment"] / ref["moment"] - 1 for g in got]))


def twisted() -> None:
    from test_rod_convergence import twisted_energies

    e = twisted_energies()
    diffs = [a - b for a, b in zip(e, e[1:], strict=False)]
    p = math.log2(diffs[-2] / diffs[-1])
    limit = e[-1] - diffs[-1] / (2**p - 1)
    print(f"Stage II, 10 m over 6 m, 0.24 × 0.015 m, ends turned 30° and 60°: energy above "
          f"the Richardson limit {limit:.3f} J")
    _header("")
    print(_row("energy / limit − 1", [(v - limit) / limit for v in e], "{:.3%}"))


def resolution() -> None:
    from test_rod_resolution import CASES, FACTORS, sweep

    print("Stage III at each fraction of the shipped edges, against 2× (energy / highest vertex)")
    print("| case | " + " | ".join(f"{f}×" for f in FACTORS[:-1]) + " | 2× |")
    print("|---" * (len(FACTORS) + 1) + "|")
    for name in CASES:
        energy, apex = sweep(name)
        cells = [f"{(a - energy[-1]) / energy[-1]:+.2%} / {(b - apex[-1]) / apex[-1]:+.2%}"
                 for a, b in zip(energy[:-1], apex[:-1], strict=True)]
        print(f"| {name} | " + " | ".join(cells) + f" | {energy[-1]:.1f} J / {apex[-1]:.3f} m |", flush=True)


def calibration() -> None:
    from test_shell_mesh import EDGES as CAL_EDGES
    from test_shell_mesh import FACTORS as CAL_FACTORS
    from test_shell_mesh import table_row

    print("Shell energy of the Stage III rod shape against the rod's and the plate reference")
    print("| case | edges | rod (J) | shell (J) | shell / plate ref. | shell / rod | membrane share "
          "| largest turning at a vertex (rad) | coupling offset, mesh − rod (mm) |")
    print("|---" * 9 + "|")
    for n in CAL_EDGES:
        for f in CAL_FACTORS:
            print(table_row(n, f), flush=True)


TABLES = {"pinned": pinned, "clamped": clamped, "twisted": twisted, "resolution": resolution,
          "calibration": calibration}

if __name__ == "__main__":
    np.set_printoptions(precision=4)
    names = sys.argv[1:] or list(TABLES)
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        sys.exit(f"unknown table {unknown[0]!r}: choose from {', '.join(TABLES)}")
    for n in names:
        TABLES[n]()
        print()
