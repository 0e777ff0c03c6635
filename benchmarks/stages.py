"""Rod stages I–III of the shipped trefoil, pentafoil and gridshell, in process.

    .venv/bin/python benchmarks/stages.py [--repeat 7] [--linear-solver pardiso]

Prints the time of loading libipopt, then, per
case, the first solve in this process (cold, the import excluded) and the median of
the warm ones, with IPOPT iterations (in all, and stages I+II+III) and the split between the kernel callbacks
(values and first derivatives, Rust through the handle), the exact Hessian (Rust),
and the rest (IPOPT itself and Python glue), and the warm median in process CPU
time (steadier than the wall clock on a shared machine). The shell stage is not run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import interlace
from interlace import nlp
from interlace.stages import run_stages

ROOT = Path(__file__).resolve().parent.parent
CASES = ("trefoil", "pentafoil", "gridshell")
KEYS = ("seconds", "iterations", "kernel_seconds", "hessian_seconds")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--linear-solver", help="Ipopt's linear_solver (pardiso: crates/kkt's, through _core)")
    args = ap.parse_args()
    options = {"linear_solver": args.linear_solver} if args.linear_solver else None
    # nlp loads libipopt at the first solve (ctypes). Timed on its own so "first" is the
    # solve itself; the import of interlace above is outside both.
    t = time.perf_counter()
    nlp.library()
    print(f"load libipopt: {(time.perf_counter() - t) * 1e3:.1f} ms")
    for name in CASES:
        design = interlace.load(ROOT / "examples" / f"{name}.json")
        runs = []
        for _ in range(args.repeat + 1):
            t, c = time.perf_counter(), time.process_time()
            _, res = run_stages(design, ipopt_options=options)
            runs.append((time.perf_counter() - t, res, time.process_time() - c))
        cold, warm = runs[0], runs[1:]
        vertices = sum(p.edges + 1 for p in design.panels)
        med = {
            k: statistics.median(sum(r[1][s].ipopt[k] for s in ("I", "II", "III")) for r in warm)
            for k in KEYS
        }
        per_stage = "+".join(f"{warm[-1][1][s].ipopt['iterations']}" for s in ("I", "II", "III"))
        total = statistics.median(r[0] for r in warm)
        cpu = statistics.median(r[2] for r in warm)
        rest = total - med["kernel_seconds"] - med["hessian_seconds"]
        print(
            f"{name} ({vertices} vertices): warm median {total * 1e3:.1f} ms over {len(warm)} runs, "
            f"first {cold[0] * 1e3:.1f} ms; {med['iterations']:.0f} it ({per_stage}); kernel "
            f"{med['kernel_seconds'] * 1e3:.1f} ms, hessian {med['hessian_seconds'] * 1e3:.1f} ms, "
            f"ipopt+glue {rest * 1e3:.1f} ms; process CPU time {cpu * 1e3:.1f} ms"
        )
        print(f"seconds_{name}={total:.4f}")


if __name__ == "__main__":
    main()
