"""Runs each shipped case study end to end and prints median wall time per stage,
in total, and the peak memory of the process that ran it (or of the largest process it
started, the one that writes the outputs, if that is larger).

    .venv/bin/python benchmarks/case_studies.py [--repeat 3] [names ...]

Each run happens in a fresh subprocess so that peak memory (ru_maxrss) is its own.
``total`` runs from before ``import interlace`` to the last output file; ``import`` is
that import. Each run does what ``interlace run`` does: load the design, check the output
folder and start the process that writes the outputs (``open_out``), solve, write. ``outputs`` is ``write_outputs`` (every file `interlace run`
writes) in wall time, ``outputs_cpu`` the same in
CPU time (all threads, and the second process that shares the output jobs: see
``interlace.output``), ``cpu`` the CPU time of the whole run (read these two on a
loaded machine; ``INTERLACE_OUTPUT_FORK=0`` writes the outputs in one process), ``outside`` is everything but the solvers' own
stage times. The second line splits ``outputs`` by group of files
(wall time, summed over both processes; ``figures: wait`` is this process waiting for
the other at the end), and gives the load average at the start of the case.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ["trefoil", "pentafoil", "gridshell", "twisted-truss", "fig2-zero-twist"]

CHILD = r"""
import time
t = time.perf_counter()
import json, os, resource, sys, tempfile
import interlace
from interlace.output import open_out, write_outputs
imported = time.perf_counter()
design = interlace.load(sys.argv[1])
with tempfile.TemporaryDirectory() as d:
    with open_out(d + "/out") as out:  # as `interlace run` does before it solves
        result = interlace.solve(design)
        solved = time.perf_counter()
        cpu = sum(os.times()[:4])  # user and system time, this process and its waited-for children
        outputs = {}
        write_outputs(result, out, timings=outputs)
timings = {"import": imported - t, **result.timings}
timings["outputs"] = time.perf_counter() - solved
timings["outputs_cpu"] = sum(os.times()[:4]) - cpu
timings["wall"] = time.perf_counter() - t
timings["cpu"] = sum(os.times()[:4])  # the whole process, all threads, and its children, from its start
timings["outside"] = timings["wall"] - sum(result.timings.get(s, 0.0) for s in ("I", "II", "III", "shell"))
peak = max(resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
print(json.dumps({"timings": timings, "outputs": outputs, "peak_mb": peak / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("names", nargs="*", default=CASES)
    args = ap.parse_args()
    for name in args.names:
        load = os.getloadavg()[0]
        runs = []
        for _ in range(args.repeat):
            out = subprocess.run(
                [sys.executable, "-c", CHILD, str(ROOT / "examples" / f"{name}.json")],
                capture_output=True, text=True, check=True,
            )
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        keys = list(runs[0]["timings"])
        med = {k: statistics.median(r["timings"].get(k, 0.0) for r in runs) for k in keys}
        peak = max(r["peak_mb"] for r in runs)
        parts = "  ".join(f"{k} {v:.2f}s" for k, v in med.items() if k not in ("wall", "total"))
        print(f"{name:<16} total {med['wall']:.2f} s  ({parts})  peak {peak:.0f} MB")
        groups = list(runs[0]["outputs"])
        out = {k: statistics.median(r["outputs"].get(k, 0.0) for r in runs) for k in groups}
        print(f"{'':<16} outputs: " + "  ".join(f"{k} {v:.2f}s" for k, v in out.items()) + f"  (load {load:.2f})")


if __name__ == "__main__":
    main()
