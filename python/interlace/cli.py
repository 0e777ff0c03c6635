"""The ``interlace`` command.

Exit codes: 0 ok; 2 bad design, arguments or output folder (nothing solved); 3 a stage
failed (the last iterate is saved); 130 interrupted (Ctrl-C) or over ``--time-limit``
(the last iterate is saved); 1 an internal error (a bug: please report it).

New subcommands: add a ``_add_<name>(sub)`` function that builds the subparser and
sets ``func``, and list it in :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from ._version import package_version
from .errors import DesignError, Interrupted, SolveError, short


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
            raise DesignError("--ipopt", f"{short(pair)} is not KEY=VALUE (e.g. --ipopt tol=1e-10)", pair)
        typed = _typed(value.strip())
        if isinstance(typed, float) and not math.isfinite(typed):
            # IPOPT takes nan and inf for a tolerance and runs on as if it were not given.
            raise DesignError("--ipopt", f"{short(pair)}: {value.strip()} is not a finite number", pair)
        out[key.strip()] = typed
    return out


class ConsoleProgress:
    """One line per stage; rewritten in place on a terminal, printed once otherwise."""

    # Off a terminal (a log file, CI), one progress line at most this often (s).
    LOG_EVERY = 5.0

    def __init__(self, stream: IO[str] | None = None, quiet: bool = False):
        self.stream: IO[str] = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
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
            pilot = info.get("pilot")
            after = (
                f", after {pilot['iterations']} in a pilot model of {max(pilot['edges'])} edges"
                if isinstance(pilot, dict) and "iterations" in pilot and pilot.get("edges")
                else ""
            )
            line = (
                f"stage {stage:<5} done: {verdict} "
                f"({info.get('iterations', ev.get('steps', '?'))} iterations{after}, "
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
        now = time.perf_counter()
        if now - self._last < (0.1 if self.tty else self.LOG_EVERY):
            return
        self._last = now
        if "iteration" in ev:
            text = f"stage {stage:<5} it {ev['iteration']:>5}  E = {ev['objective']:.6e} J"
            if "infeasibility" in ev:  # an IPOPT iterate (m); the shell's Newton iterate has a residual (N)
                text += f"  infeasibility {ev['infeasibility']:.1e}"
            elif "residual" in ev:
                text += f"  residual {ev['residual']:.2g} N"
        else:
            text = f"stage {stage:<5} step {ev.get('step', '?'):>6}  intersections {ev.get('intersections', '?')}"
        if self.tty:
            self.stream.write("\r\x1b[2K" + text)
        else:
            self.stream.write(f"{text}  ({now - self._t0:.0f} s)\n")
        self.stream.flush()


def _cmd_schema(args: argparse.Namespace) -> int:
    from .design import schema

    print(json.dumps(schema(), indent=2))
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .design import load

    d = load(args.design)
    print(
        f"{args.design}: ok — {len(d.panels)} panels, {len(d.overlaps)} overlaps, "
        f"{sum(p.edges for p in d.panels)} rod edges"
    )
    return 0


def parse_stages(text: str) -> tuple[str, ...]:
    """``"I,II"`` → ``("I", "II")``, checked (names, order) before anything is solved."""
    from .pipeline import check_stages

    return check_stages(tuple(s.strip() for s in text.split(",") if s.strip()))


def _cmd_run(args: argparse.Namespace) -> int:
    """``run DESIGN``: a folder of outputs (``--out``, default out/<design name>); with
    DESIGN ``-`` the design is read from standard input, and with ``--json`` the result
    JSON goes to standard output (then a folder is written only if ``--out`` is given)."""
    from .output import OutFolder, default_out, open_out, summary, write_failure, write_outputs
    from .pipeline import solve

    design = _read_design(args.design)
    if args.edges is not None:
        design = design.with_edges(args.edges)
    stages = parse_stages(args.stages)
    if args.shell == "always" and "III" not in stages:
        # The shell stage starts from Stage III's shape: without it the flag did nothing.
        raise DesignError(
            "--shell", f"always needs stage III: --stages {','.join(stages)} ends before it (give --stages I,II,III)"
        )
    options = parse_ipopt(args.ipopt or [])
    if args.time_limit is not None and not args.time_limit > 0:
        raise DesignError("--time-limit", f"{args.time_limit!r} is not allowed: must be > 0 seconds")
    out: OutFolder | None = None
    if args.out is not None or not args.json:
        if args.out is None and args.design == "-":
            raise DesignError("--out", "is required with a design on standard input (or --json)")
        # Checked now; where a CPU is free, the process that writes the files sets itself
        # up while the design is solved (ended when this block is left).
        out = open_out(args.out if args.out is not None else default_out(design.name, args.design))
    try:
        progress = ConsoleProgress(quiet=args.quiet)
        try:
            result = solve(
                design,
                stages=stages,
                ipopt_options=options,
                progress=progress,
                shell=args.shell,
                time_limit=args.time_limit,
            )
        except SolveError as e:
            path = write_failure(e, out) if out is not None else None
            print(f"\nerror: {e}" if isinstance(e, Interrupted) else f"error: {e}", file=sys.stderr)
            if path:
                print(f"the last iterate is in {path}", file=sys.stderr)
            if args.json:
                print(json.dumps({"error": str(e), "stage": e.stage, "status": e.status, "hint": e.hint}))
            return 130 if isinstance(e, Interrupted) else 3
        if out is not None:
            write_outputs(result, out, scale=args.scale)
        for line in result.warnings():
            print(f"warning: {line}", file=sys.stderr)
        if args.json:
            from .result import dumps

            sys.stdout.write(dumps(result.to_dict(), indent=None) + "\n")
            sys.stdout.flush()
        if out is not None and not args.quiet:
            print(summary(out.path), file=sys.stderr)
        return 0
    finally:
        if out is not None:
            out.close()


def _cmd_report(args: argparse.Namespace) -> int:
    from .output import rewrite_report

    path = Path(args.dir)
    if not (path / "result.json").is_file():
        raise DesignError(str(path), "has no result.json (run `interlace run DESIGN --out DIR` first)")
    rewrite_report(path, scale=args.scale)
    print(f"wrote {path}/report.md and figures", file=sys.stderr)
    return 0


def _read_design(source: str) -> Any:
    """A design from a file, or from standard input for ``-`` (same limits as a file)."""
    from .design import LIMITS, from_dict, load, parse_json

    if source != "-":
        return load(source)
    limit = LIMITS["file_bytes"]
    text = sys.stdin.read(limit + 1)
    if len(text) > limit:
        raise DesignError("-", f"standard input holds more than {limit} characters: not a design", None)
    return from_dict(parse_json(text, "-"))


def _add_json(p: argparse.ArgumentParser) -> None:
    """``run``'s --json (and DESIGN = ``-`` for standard input)."""
    p.add_argument(
        "--json",
        action="store_true",
        help="write the result JSON (result.json's content) on standard output; DESIGN may be - for stdin",
    )


def _cmd_serve(args: argparse.Namespace) -> int:
    from .serve import make_server

    try:
        server = make_server(args.host, args.port)
    except OSError as e:  # in use, not this machine's address, or a host name that resolves to none
        raise DesignError(
            "--host/--port", f"cannot listen on {args.host}:{args.port} ({e.strerror or e})", args.port
        ) from None
    host, port = server.server_address[:2]
    host = host.decode() if isinstance(host, bytes) else host
    print(
        f"interlace: Hops endpoint on http://{host}:{port}/interlace and /interlace_lines (Ctrl-C stops)",
        file=sys.stderr,
    )
    try:
        server.serve_forever()
    finally:
        server.server_close()
    return 0


def _port(value: str) -> int:
    """A TCP port, 0-65535 (0: any free one)."""
    try:
        port = int(value)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{value!r} is not a port (0 to 65535)")
    return port


def _add_serve(sub: Any) -> None:
    p = sub.add_parser("serve", help="serve the solve as a Grasshopper Hops endpoint")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1, this machine only)"
    )
    p.add_argument("--port", type=_port, default=5000, help="port (default 5000, Hops' usual)")
    p.set_defaults(func=_cmd_serve)


def _cmd_view(args: argparse.Namespace) -> int:
    from .viewer import run_viewer

    return run_viewer(args.design, host=args.host, port=args.port, edges=args.edges)


def _add_view(sub: Any) -> None:
    p = sub.add_parser(
        "view", help="a live viewer in the browser: turn the twists and offsets, see the result"
    )
    p.add_argument("design", help="design file (JSON)")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1, this machine only)"
    )
    p.add_argument("--port", type=_port, default=8080, help="port (default 8080)")
    p.add_argument("--edges", type=int, help="override every panel's number of edges (coarser is livelier)")
    p.set_defaults(func=_cmd_view)


def _positive_scale(value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        x = float("nan")
    if not (x > 0 and x != float("inf")):
        raise argparse.ArgumentTypeError(f"{value!r} is not a number > 0 (the SVG sheets are drawn 1:SCALE)")
    return x


def _add_scale(p: argparse.ArgumentParser) -> None:
    """--scale N: the SVG cutting sheets at 1:N (the DXF cut files are always 1:1)."""
    p.add_argument(
        "--scale",
        type=_positive_scale,
        default=1.0,
        metavar="N",
        help="draw the SVG cutting sheets at 1:N (default 1, full size; the DXF files are always 1:1)",
    )


def _add_run(sub: Any) -> None:
    p = sub.add_parser("run", help="form-find a design and write results")
    p.add_argument("design", help="design file (JSON), or - for standard input")
    p.add_argument(
        "--out",
        help="output folder, replaced as a whole (default out/<design name>)",
    )
    p.add_argument("--stages", default="I,II,III", help="stages to run, e.g. I or I,II (default I,II,III)")
    p.add_argument("--ipopt", action="append", metavar="KEY=VALUE", help="any IPOPT option (repeatable)")
    p.add_argument("--edges", type=int, help="override every panel's number of edges")
    p.add_argument(
        "--time-limit",
        type=float,
        metavar="SECONDS",
        help="stop after this much wall-clock time, saving the last iterate (exit 130)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--shell",
        choices=("auto", "always", "never"),
        help="shell stage after III: where panels cross (auto, the default), always, or never",
    )
    _add_scale(p)
    _add_json(p)
    p.set_defaults(func=_cmd_run)


def _add_validate(sub: Any) -> None:
    p = sub.add_parser("validate", help="check a design file without solving")
    p.add_argument("design")
    p.set_defaults(func=_cmd_validate)


def _add_schema(sub: Any) -> None:
    p = sub.add_parser("schema", help="print the JSON Schema of design files")
    p.set_defaults(func=_cmd_schema)


def _add_report(sub: Any) -> None:
    p = sub.add_parser("report", help="re-render report and figures from a saved result")
    p.add_argument("dir")
    _add_scale(p)
    p.set_defaults(func=_cmd_report)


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


# One function per subcommand: other modules' commands are added to this list.
SUBCOMMANDS: list[Callable[[Any], None]] = [
    _add_run,
    _add_validate,
    _add_schema,
    _add_report,
    _add_serve,
    _add_view,
    _add_sweep_parser,
]


class _Version(argparse.Action):
    """``--version``: argparse's own action wants the text when the parser is built, and
    reading it costs every command ~25 ms (see _version)."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        print(f"interlace {package_version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="interlace",
        description="Form-finding of bent, twisted and interlaced timber panels.",
    )
    ap.add_argument("--version", action=_Version, help="show the version and exit")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return ap


def _quiet_broken_pipe() -> None:
    """`interlace schema | head`: the reader left; point stdout at /dev/null so the
    interpreter's final flush does not fail too."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 0
    except DesignError as e:
        if args.debug:
            raise
        print(f"error: {e}" if "\n" not in str(e) else f"error: {len(e.errors)} problems:\n{e}", file=sys.stderr)
        return 2
    except SolveError as e:  # `view`'s first solve (`run` handles its own, saving the iterate)
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 130 if isinstance(e, Interrupted) else 3
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 — the last line of defence for users
        if args.debug:
            raise
        print(
            f"internal error: {type(e).__name__}: {short(str(e), 200)} (run with --debug for a traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
