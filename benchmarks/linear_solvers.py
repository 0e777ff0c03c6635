"""Rod stages I–III of the 75 designs with MUMPS and with interlace's own KKT solver.

    .venv/bin/python benchmarks/linear_solvers.py [--json out.json] [filters ...]

The designs are the four case studies, ``benchmarks/variants.py``'s variants and its
``--wide`` family (the woven designs of tests/woven.py included). Each design's stages
run once with ``linear_solver mumps`` and once with ``linear_solver pardiso`` (the
Pardiso entry points of ``interlace._core``, crates/kkt); one row per design: each
stage's energy and iterations both ways, and the largest relative difference of the
stage energies. The shell stage is not run. ``filters`` keep the designs whose label
contains one of them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from variants import variants  # noqa: E402

import interlace  # noqa: E402
from interlace import _core  # noqa: E402
from interlace.design import Design  # noqa: E402
from interlace.errors import SolveError  # noqa: E402
from interlace.stages import run_stages  # noqa: E402

STAGES = ("I", "II", "III")
SOLVERS = ("mumps", "pardiso")


def designs() -> list[tuple[str, Callable[[], Design]]]:
    out: list[tuple[str, Callable[[], Design]]] = []
    for name in ("trefoil", "pentafoil", "gridshell", "twisted-truss"):
        out.append((name, lambda name=name: interlace.load(ROOT / "examples" / f"{name}.json")))
    return out + variants(False) + variants(True)


def stages(design: Design, solver: str) -> dict[str, Any]:
    t = time.process_time()
    calls = _core.pardiso_calls()[1]
    try:
        _, res = run_stages(design, ipopt_options={"linear_solver": solver})
    except SolveError as e:
        return {"error": f"{e.stage}: {str(e)[:120]}"}
    return {
        "cpu": time.process_time() - t,
        "energy": [float(res[s].energy["total"]) for s in STAGES],
        "iterations": [int(res[s].ipopt["iterations"]) for s in STAGES],
        "our_factorizations": _core.pardiso_calls()[1] - calls,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path)
    ap.add_argument("filters", nargs="*")
    args = ap.parse_args()
    rows = []
    for label, make in designs():
        if args.filters and not any(f in label for f in args.filters):
            continue
        d = make()
        row: dict[str, Any] = {"design": label}
        for solver in SOLVERS:
            row[solver] = stages(d, solver)
        m, p = row["mumps"], row["pardiso"]
        if "energy" in m and "energy" in p:
            row["rel"] = max(abs(a - b) / abs(a) for a, b in zip(m["energy"], p["energy"], strict=True))
            print(
                f"{label}: III {m['energy'][2]:.9f} / {p['energy'][2]:.9f} J, rel {row['rel']:.1e}; "
                f"it {'+'.join(map(str, m['iterations']))} / {'+'.join(map(str, p['iterations']))}; "
                f"cpu {m['cpu'] * 1e3:.0f} / {p['cpu'] * 1e3:.0f} ms",
                flush=True,
            )
        else:
            print(f"{label}: mumps {m.get('error', 'ok')} / pardiso {p.get('error', 'ok')}", flush=True)
        rows.append(row)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
