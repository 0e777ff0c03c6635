"""Stages I–III for one panel and for three crossing panels (the trefoil), 100 edges each.

    .venv/bin/python benchmarks/stages.py [--repeat 7]

Prints, per case and stage, the median wall time, IPOPT iterations and the split
between the kernel callbacks (Rust through the handle), the finite-difference
Hessian, and the rest (IPOPT itself and Python glue).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import interlace
from interlace.design import from_dict

ROOT = Path(__file__).resolve().parent.parent


def one_panel():
    return from_dict(
        {
            "panels": [
                {
                    "name": "P",
                    "length": 8.0,
                    "width": 0.24,
                    "thickness": 0.015,
                    "start": [0, 0, 0],
                    "end": [6, 0, 0],
                    "edges": 100,
                    "twist_deg": [30, 30],
                }
            ]
        }
    )


def three_panels():
    return interlace.load(ROOT / "examples" / "trefoil.json").with_edges(100)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    for label, make in (("1 panel x 100 edges", one_panel), ("3 panels x 100 edges", three_panels)):
        design = make()
        runs = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            res = interlace.solve(design)
            runs.append((time.perf_counter() - t, res))
        print(f"{label}: median total {statistics.median(r[0] for r in runs):.3f} s over {args.repeat} runs")
        for stage in ("I", "II", "III"):
            infos = [r[1].stages[stage].ipopt for r in runs]
            med = {
                k: statistics.median(i[k] for i in infos)
                for k in ("seconds", "iterations", "kernel_seconds", "hessian_seconds", "setup_seconds")
            }
            rest = med["seconds"] - med["kernel_seconds"] - med["hessian_seconds"] - med["setup_seconds"]
            print(
                f"  stage {stage:<3} {med['seconds']:.3f} s  {med['iterations']:.0f} it  "
                f"kernel {med['kernel_seconds']:.3f}  hessian {med['hessian_seconds']:.3f}  "
                f"setup {med['setup_seconds']:.3f}  ipopt+glue {rest:.3f}"
            )
        last = statistics.median(r[0] for r in runs)
    print(f"seconds_three_panels={last:.3f}")


if __name__ == "__main__":
    main()
