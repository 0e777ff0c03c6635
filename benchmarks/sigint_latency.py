"""How long `interlace run` takes to stop after Ctrl-C, on a large design.

    .venv/bin/python benchmarks/sigint_latency.py [--design examples/gridshell.json]
        [--edges 2000] [--stages I,II,III] [--delays 2 4 6 8 10]

Each run is a fresh `interlace run` subprocess on the design with every panel at
``--edges``; SIGINT is sent ``delay`` seconds after the first progress line of a
solve, and the time from the signal to the process's exit (exit 130, the last
iterate written) is the latency. Prints each run, then the median and the largest.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def big_design(path: Path, edges: int, folder: Path) -> Path:
    d = json.loads(path.read_text())
    for p in d["panels"]:
        p["edges"] = edges
    out = folder / f"{path.stem}-{edges}.json"
    out.write_text(json.dumps(d))
    return out


def one(design: Path, stages: str, delay: float, folder: Path) -> tuple[float, int, str, bool]:
    out = folder / f"out-{delay}"
    p = subprocess.Popen(
        [sys.executable, "-m", "interlace", "run", str(design), "--stages", stages, "--shell", "never",
         "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stderr is not None
    last = ""
    for line in p.stderr:
        last = line
        if " it " in line or line.startswith("stage I     it"):
            break
    time.sleep(delay)
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    rest = p.communicate(timeout=600)[1]
    latency = time.perf_counter() - sent
    lines = [ln for ln in (last + rest).splitlines() if ln.startswith("stage ")]
    saved = out.is_dir() and any(n.startswith("last_iterate_stage_") for n in os.listdir(out))
    return latency, p.returncode, lines[-1] if lines else "", saved


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--design", default=str(ROOT / "examples" / "gridshell.json"))
    ap.add_argument("--edges", type=int, default=2000)
    ap.add_argument("--stages", default="I,II,III")
    ap.add_argument("--delays", type=float, nargs="+", default=[2.0, 4.0, 6.0, 8.0, 10.0])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        design = big_design(Path(args.design), args.edges, folder)
        latencies = []
        for delay in args.delays:
            latency, code, where, saved = one(design, args.stages, delay, folder)
            latencies.append(latency)
            print(f"SIGINT {delay:5.1f} s into the solve: exit {code} after {latency:.3f} s, "
                  f"last iterate saved: {saved}; last progress: {where}")
        print(f"latency median {statistics.median(latencies):.3f} s, max {max(latencies):.3f} s "
              f"({len(latencies)} runs, {Path(args.design).name} at {args.edges} edges per panel)")


if __name__ == "__main__":
    main()
