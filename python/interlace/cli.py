"""The ``interlace`` command.

Exit codes: 0 ok, 2 bad design or arguments, 3 solver failure, 1 anything unexpected.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from . import __version__
from .errors import DesignError, SolveError


def _typed(value: str) -> Any:
    for cast in (int, float):
        try:
            return cast(value)
        except ValueError:
            pass
    return value


def parse_ipopt(pairs: list[str]) -> dict[str, Any]:
    """``["tol=1e-10", "max_iter=500"]`` → ``{"tol": 1e-10, "max_iter": 500}``."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise DesignError("--ipopt", f"{pair!r} is not KEY=VALUE (e.g. --ipopt tol=1e-10)", pair)
        out[key.strip()] = _typed(value.strip())
    return out


class ConsoleProgress:
    """One line per stage; rewritten in place on a terminal, printed once otherwise."""

    def __init__(self, stream=sys.stderr, quiet: bool = False):
        self.stream = stream
        self.quiet = quiet
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._last = 0.0
        self._t0 = time.perf_counter()

    def __call__(self, ev: dict[str, Any]) -> None:
        if self.quiet:
            return
        stage = ev.get("stage", "")
        if ev.get("event") == "start":
            self._t0 = time.perf_counter()
            if self.tty:
                self.stream.write(f"stage {stage:<5} starting…")
                self.stream.flush()
            return
        if ev.get("event") == "done":
            info = ev.get("ipopt", {})
            verdict = {0: "converged", 1: "converged to the acceptable tolerance"}.get(
                info.get("status"), info.get("message", "")
            )
            line = (
                f"stage {stage:<5} done: {verdict} "
                f"({info.get('iterations', ev.get('steps', '?'))} iterations, "
                f"{time.perf_counter() - self._t0:.2f} s)"
            )
            if "intersections" in ev:
                took = time.perf_counter() - self._t0
                if ev.get("ran") is False:
                    line = f"stage {stage:<5} done: the Stage III meshes do not cross, nothing to relax ({took:.2f} s)"
                else:
                    line = (
                        f"stage {stage:<5} done: {ev.get('initial_intersections', '?')} crossing triangle pairs "
                        f"resolved, {ev['intersections']} left ({ev.get('steps')} steps"
                    )
                    if ev.get("static_iterations") is not None:
                        line += (
                            f"; at rest after {ev['static_iterations']} Newton iterations, "
                            f"residual {ev['residual']:.2g} N"
                        )
                    line += f", {took:.2f} s)"
            self.stream.write(("\r\x1b[2K" if self.tty else "") + line + "\n")
            self.stream.flush()
            return
        if not self.tty:
            return
        now = time.perf_counter()
        if now - self._last < 0.1:
            return
        self._last = now
        if "iteration" in ev:
            text = f"stage {stage:<5} it {ev['iteration']:>5}  E = {ev['objective']:.6e} J  infeasibility {ev['infeasibility']:.1e}"
        else:
            text = f"stage {stage:<5} step {ev.get('step', '?'):>6}  intersections {ev.get('intersections', '?')}"
        self.stream.write("\r\x1b[2K" + text)
        self.stream.flush()


def _cmd_schema(args) -> int:
    from .design import schema

    print(json.dumps(schema(), indent=2))
    return 0


def _cmd_validate(args) -> int:
    from .design import load

    d = load(args.design)
    print(
        f"{args.design}: ok — {len(d.panels)} panels, {len(d.overlaps)} overlaps, "
        f"{sum(p.edges for p in d.panels)} rod edges"
    )
    return 0


def _cmd_run(args) -> int:
    from .design import load
    from .output import write_outputs
    from .pipeline import solve

    design = load(args.design)
    if args.edges is not None:
        design = design.with_edges(args.edges)
    stages = tuple(s.strip() for s in args.stages.split(",") if s.strip())
    options = parse_ipopt(args.ipopt or [])
    progress = ConsoleProgress(quiet=args.quiet)
    out = Path(args.out)
    try:
        result = solve(design, stages=stages, ipopt_options=options, progress=progress, shell=args.shell)
    except SolveError as e:
        path = _save_last_iterate(out, e)
        print(f"error: {e}", file=sys.stderr)
        if path:
            print(f"the last iterate is in {path}", file=sys.stderr)
        return 3
    write_outputs(result, out)
    if not args.quiet:
        print(f"wrote {out}/result.json", file=sys.stderr)
    return 0


def _save_last_iterate(out: Path, e: SolveError) -> Path | None:
    from .result import write_atomic

    if e.last_iterate is None:
        return None
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"last_iterate_stage_{e.stage}.json"
    doc = {
        "error": str(e),
        "stage": e.stage,
        "status": e.status,
        "message": e.ipopt_message,
        "hint": e.hint,
        "last_iterate": e.last_iterate.to_dict() if hasattr(e.last_iterate, "to_dict") else e.last_iterate,
    }
    write_atomic(path, json.dumps(doc, indent=1))
    return path


def _cmd_report(args) -> int:
    from .output import write_report
    from .result import Result

    path = Path(args.dir)
    if not (path / "result.json").is_file():
        raise DesignError(str(path), "has no result.json (run `interlace run DESIGN --out DIR` first)")
    write_report(Result.load(path), path)
    print(f"wrote {path}/report.md and figures", file=sys.stderr)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``interlace sweep SPEC --out DIR``, ``interlace sweep report DIR``, ``interlace sweep schema``."""
    if args.spec == "schema" and not Path(args.spec).is_file():
        from .sweep.spec import schema as sweep_schema

        print(json.dumps(sweep_schema(), indent=2))
        return 0
    if args.spec == "report" and not Path(args.spec).is_file():
        from .sweep.report import write

        if not args.dir:
            raise DesignError("sweep report", "needs the sweep's folder: interlace sweep report DIR")
        path = write(args.dir, best=args.best)
        print(f"wrote {path}", file=sys.stderr)
        return 0
    if args.dir:
        raise DesignError(
            "sweep", f"unexpected argument {args.dir!r} (did you mean --out {args.dir}?)", args.dir
        )
    if not args.out:
        raise DesignError("--out", "a sweep needs its result folder: interlace sweep SPEC --out DIR")
    from .sweep import sweep

    df = sweep(
        args.spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        memory_limit=args.memory_limit,
        timeout=args.timeout,
        warm_start=False if args.no_warm_start else None,
        retry_failed=args.retry_failed,
        progress=None if args.quiet else sys.stderr,
    )
    ok = int((df["status"] == "ok").sum())
    if not args.quiet:
        print(
            f"{ok} of {len(df)} variants ok; table in {args.out}/table.parquet and table.csv", file=sys.stderr
        )
    return 0


def _add_sweep_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="solve variants of a design on Dask (interlace sweep SPEC --out DIR; sweep report DIR; sweep schema)",
    )
    p.add_argument(
        "spec",
        help="sweep file (JSON); or 'report' followed by a sweep folder; or 'schema' (prints the JSON Schema)",
    )
    p.add_argument("dir", nargs="?", help=argparse.SUPPRESS)
    p.add_argument("--out", help="result folder (rerun with the same folder to resume)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler (default: a LocalCluster)"
    )
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--memory-limit", help="memory per LocalCluster worker, e.g. 2GB (default: RAM / workers)")
    p.add_argument("--timeout", type=float, help="seconds per variant (default: the sweep file's, else 900)")
    p.add_argument("--no-warm-start", action="store_true", help="solve every variant from scratch")
    p.add_argument("--retry-failed", action="store_true", help="solve failed variants again")
    p.add_argument("--best", type=int, default=6, help="report: variants in the ranking and the gallery")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_sweep)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="interlace",
        description="Form-finding of bent, twisted and interlaced timber panels.",
    )
    ap.add_argument("--version", action="version", version=f"interlace {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="form-find a design and write results")
    p.add_argument("design", help="design file (JSON)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--stages", default="I,II,III", help="stages to run, e.g. I or I,II (default I,II,III)")
    p.add_argument("--ipopt", action="append", metavar="KEY=VALUE", help="any IPOPT option (repeatable)")
    p.add_argument("--edges", type=int, help="override every panel's number of edges")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--shell",
        choices=("auto", "always", "never"),
        help="shell stage after III: where panels cross (auto, the default), always, or never",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("validate", help="check a design file without solving")
    p.add_argument("design")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("schema", help="print the JSON Schema of design files")
    p.set_defaults(func=_cmd_schema)

    p = sub.add_parser("report", help="re-render report and figures from a saved result")
    p.add_argument("dir")
    p.set_defaults(func=_cmd_report)

    _add_sweep_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except DesignError as e:
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 — the last line of defence for users
        if args.debug:
            raise
        print(f"internal error: {type(e).__name__}: {e} (run with --debug for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
