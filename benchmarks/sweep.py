"""Sweep throughput: variants per minute with 1 and 2 LocalCluster workers, and what
warm starts (Stages I and II solved once per layout) save.

    .venv/bin/python benchmarks/sweep.py [--edges 60] [--shell never] [--workers 1,2]

The sweep is examples/sweeps/trefoil.json (8 crossing orders x 3 end twists) at the
given resolution, run into a fresh temporary store each time. "run" is the time from
the first task submitted to the last variant stored; the cluster's start is reported
apart. Per variant: the median of the tasks' own wall times.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

import interlace

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--edges", type=int, default=60)
    ap.add_argument("--shell", default="never", choices=("auto", "always", "never"))
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args()
    spec = json.loads((ROOT / "examples" / "sweeps" / "trefoil.json").read_text())
    spec.update(base=str(ROOT / "examples" / "trefoil.json"), edges=args.edges, shell=args.shell)
    print(f"trefoil, 8 orders x 3 twists, {args.edges} edges, shell {args.shell}")
    for n in (int(w) for w in args.workers.split(",")):
        runs = {}
        for warm in (False, True):
            with tempfile.TemporaryDirectory() as out:
                df = interlace.sweep(dict(spec, warm_start=warm), out, workers=n, progress=None)
            info = df.attrs["sweep"]
            ok = int((df["status"] == "ok").sum())
            runs[warm] = info["run_seconds"]
            print(
                f"workers={n} warm_start={str(warm):<5} variants={len(df)} ok={ok} "
                f"run={info['run_seconds']:.2f}s variants_per_min={60 * len(df) / info['run_seconds']:.0f} "
                f"median_variant={statistics.median(df['seconds']):.3f}s cluster_start={info['cluster_seconds']:.1f}s"
            )
        print(f"workers={n} warm-start speed-up (run time cold / warm) = {runs[False] / runs[True]:.2f}")


if __name__ == "__main__":
    main()
