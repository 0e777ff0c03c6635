"""Issue 15, the runs: output folders, interrupts and time limits, exit codes, and
what the command prints — each through the real command line."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import big_design

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

ROOT = Path(__file__).resolve().parent.parent


def pair(name="pair", edges=12, twist=(20, -10), **top) -> dict:
    return {
        "name": name,
        "panels": [
            {"name": "A", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [0, 0, 0], "end": [6, 0, 0],
             "edges": edges, "twist_deg": list(twist)},
            {"name": "B", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [3, -3, 0], "end": [3, 3, 0],
             "edges": edges, "twist_deg": [-twist[0], twist[1]]},
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
        **top,
    }


# A RuntimeWarning in the command is an error (exit 1), so that none reaches users.
WARNINGS_ARE_ERRORS = {**os.environ, "PYTHONWARNINGS": "error::RuntimeWarning"}


def run(*args, cwd=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "interlace", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env=WARNINGS_ARE_ERRORS,
    )


@pytest.fixture
def design(tmp_path):
    path = tmp_path / "pair.json"
    path.write_text(json.dumps(pair()))
    return path


def no_traceback(r):
    assert "Traceback" not in r.stderr and "panicked" not in r.stderr, r.stderr


@pytest.mark.parametrize(
    "out,message",
    [
        ("", "'' is not a folder name"),
        ("/dev/null", "exists and is not a folder"),
        ("{file}", "exists and is not a folder"),
        ("{file}/under", "cannot create the folder"),
        ("{other}", "not an interlace output folder"),
        (".", "names no folder of its own"),
    ],
    ids=["empty", "dev-null", "a file", "under a file", "a foreign folder", "dot"],
)
def test_out_is_checked_before_solving(design, tmp_path, out, message):
    f = tmp_path / "afile"
    f.write_text("x")
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("keep me")
    r = run("run", design, "--out", out.format(file=f, other=other), "--quiet", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "stage" not in r.stderr  # nothing was solved
    assert (other / "thesis.tex").read_text() == "keep me"
    no_traceback(r)


def test_default_out_and_summary(design, tmp_path):
    r = run("run", design, "--stages", "I", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "pair"
    assert (out / "result.json").is_file()
    summary = r.stderr.strip().splitlines()[-1]
    assert summary.startswith("wrote out/pair/: ") and "result.json" in summary and "figures/ (" in summary


def test_reruns_replace_the_whole_folder(design, tmp_path):
    out = tmp_path / "o"
    assert run("run", design, "--out", out, "--stages", "I", "--quiet").returncode == 0
    (out / "stray.txt").write_text("from an older run")
    # A failed rerun: only its last iterate, no stale result.json beside it.
    r = run("run", design, "--out", out, "--stages", "I", "--ipopt", "max_iter=1", "--quiet")
    assert r.returncode == 3, r.stderr
    assert sorted(p.name for p in out.iterdir() if p.name != ".interlace-output") == ["last_iterate_stage_I.json"]
    # A successful rerun: no stale last iterate.
    assert run("run", design, "--out", out, "--stages", "I", "--quiet").returncode == 0
    assert (out / "result.json").is_file() and not list(out.glob("last_iterate_*"))
    assert not list(tmp_path.glob(".o.*"))  # no staging folder left behind


def test_stale_staging_folders_are_cleaned(design, tmp_path):
    out = tmp_path / "o"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".o.staging-{dead.stdout.strip()}-abc"
    stale.mkdir()
    (stale / "result.json").write_text("{}")
    assert run("run", design, "--out", out, "--stages", "I", "--quiet").returncode == 0
    assert not stale.exists()


def test_result_json_is_strict_json(design, tmp_path):
    out = tmp_path / "o"
    assert run("run", design, "--out", out, "--quiet").returncode == 0

    def refuse(name):
        raise AssertionError(f"{name} in result.json")

    for f in ("result.json", "report.json"):
        doc = json.loads((out / f).read_text(), parse_constant=refuse)
        assert doc


def test_report_on_a_bad_result_is_exit_2_and_changes_nothing(design, tmp_path):
    out = tmp_path / "o"
    assert run("run", design, "--out", out, "--stages", "I", "--quiet").returncode == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    (out / "result.json").write_text('{"stages": {"I": {"panels": 3}}, "design": {}}')
    before[Path("result.json")] = (out / "result.json").read_bytes()
    r = run("report", out)
    assert r.returncode == 2, r.stderr
    no_traceback(r)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before


@pytest.mark.parametrize(
    "args,message",
    [
        (["--stages", "IV"], "'IV' is not a stage"),
        (["--stages", ""], "no stage given"),
        (["--stages", "I,III"], "stages run in order"),
        (["--ipopt", "tol"], "'tol' is not KEY=VALUE"),
        (["--ipopt", "no_such_option=3"], "refused by IPOPT"),
        (["--time-limit", "0"], "--time-limit: 0.0 is not allowed"),
    ],
    ids=["IV", "empty", "gap", "no value", "unknown", "time limit 0"],
)
def test_bad_arguments_are_exit_2(design, tmp_path, args, message):
    r = run("run", design, "--out", tmp_path / "o", "--quiet", *args)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr
    no_traceback(r)


def test_limited_memory_hessian_from_the_readme_runs(design, tmp_path):
    """The paper's L-BFGS (once an AttributeError, exit 1) solves Stage I; on the twisted
    Stage II it needs thousands of iterations and may end in IPOPT's restoration failure,
    which must then be a solver failure (exit 3) with IPOPT's word, never an internal error."""
    r = run("run", design, "--out", tmp_path / "o", "--stages", "I", "--quiet",
            "--ipopt", "hessian_approximation=limited-memory")
    assert r.returncode == 0, r.stderr
    r = run("run", design, "--out", tmp_path / "o2", "--stages", "I,II", "--quiet",
            "--ipopt", "hessian_approximation=limited-memory")
    assert r.returncode in (0, 3), r.stderr
    no_traceback(r)
    if r.returncode == 3:
        assert "IPOPT status" in r.stderr and (tmp_path / "o2" / "last_iterate_stage_II.json").is_file()


def test_names_with_mathtext_and_odd_characters_run(tmp_path):
    d = pair(name="$x^2$ \\alpha {", edges=10)
    d["panels"][0]["name"] = "A$_{"
    d["panels"][1]["name"] = "../B\\"
    d["overlaps"][0].update(over="A$_{", under="../B\\")
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(d))
    r = run("run", path, "--out", tmp_path / "o", "--quiet")
    assert r.returncode == 0, r.stderr
    sheets = sorted(p.name for p in (tmp_path / "o" / "fabrication").glob("*.svg"))
    assert all("/" not in s and not s.startswith(".") for s in sheets) and len(sheets) == 2


def test_schema_into_a_closed_pipe(tmp_path):
    r = subprocess.run(
        f"{sys.executable} -m interlace schema | head -n 2", shell=True, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and r.stdout.count("\n") == 2
    assert r.stderr == "", r.stderr


def test_progress_is_printed_off_a_terminal(tmp_path):
    path = tmp_path / "d.json"
    path.write_text(json.dumps(pair(edges=12)))
    r = run("run", path, "--out", tmp_path / "o", "--stages", "I")
    assert r.returncode == 0
    assert "stage I     done: converged" in r.stderr


def test_the_progress_line_of_stage_three_names_its_pilot_model(tmp_path):
    # 12 edges a panel: Stage III goes through the pilot model (50 edges a panel), whose
    # iterations and time would otherwise be nowhere in the line or the timings.
    path = tmp_path / "d.json"
    path.write_text(json.dumps(pair(edges=12)))
    r = run("run", path, "--out", tmp_path / "o", "--shell", "never")
    assert r.returncode == 0, r.stderr
    assert re.search(r"stage III   done: converged \(\d+ iterations, after \d+ in a pilot model of 50 edges, ", r.stderr), r.stderr
    res = json.loads((tmp_path / "o" / "result.json").read_text(encoding="utf-8"))
    pilot = res["stages"]["III"]["ipopt"]["pilot"]
    assert res["timings"]["III"] >= pilot["seconds"] + res["stages"]["III"]["ipopt"]["seconds"] - 1e-9




def test_time_limit_stops_with_the_last_iterate(tmp_path):
    out = tmp_path / "o"
    r = run("run", big_design(tmp_path), "--out", out, "--stages", "I", "--time-limit", "0.5", "--quiet")
    assert r.returncode == 130, r.stderr
    assert "wall-clock limit of 0.5 s" in r.stderr
    doc = json.loads((out / "last_iterate_stage_I.json").read_text())
    assert len(doc["last_iterate"]["panels"]) == 22
    assert not (out / "result.json").exists()


@pytest.mark.parametrize("stage", ["ipopt", "shell"])
def test_sigint_stops_the_run_with_exit_130(tmp_path, stage):
    out = tmp_path / "o"
    if stage == "ipopt":
        args, wait_for, wait = [big_design(tmp_path), "--stages", "I"], "stage I     it", 0.5
    else:
        # the gridshell's shell stage takes 1.5 s on a quiet machine (the trefoil's, 0.4 s,
        # ended before a signal 0.5 s after Stage III arrived)
        args, wait_for, wait = [ROOT / "examples" / "gridshell.json"], "stage III   done", 0.2
    p = subprocess.Popen(
        [sys.executable, "-m", "interlace", "run", *map(str, args), "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stderr is not None
    for line in p.stderr:
        if line.startswith(wait_for):
            break
    time.sleep(wait)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=300)[1]
    assert p.returncode == 130, err
    assert "interrupted (SIGINT)" in err
    names = [n for n in os.listdir(out) if n != ".interlace-output"]
    assert len(names) == 1 and names[0].startswith("last_iterate_stage_")


def test_progress_lines_off_a_terminal_are_throttled_not_dropped():
    import io

    from interlace.cli import ConsoleProgress

    stream = io.StringIO()
    progress = ConsoleProgress(stream)
    progress.LOG_EVERY = 0.0
    progress({"stage": "shell", "event": "start"})
    for step in (50, 100):
        progress({"stage": "shell", "step": step, "intersections": 3})
        time.sleep(0.01)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and all(line.startswith("stage shell step") for line in lines)
    assert "\x1b" not in stream.getvalue()  # no terminal control codes in a log


CORPUS_STDERR = r"""
import copy, json, sys, tempfile
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from test_bad_input import CORPUS, mutated
from test_bad_input_run import pair
from interlace import cli
tmp = Path(tempfile.mkdtemp())
for name, mutate, _ in CORPUS:
    if name == "design name 50 MB":
        continue  # the size limit, tested on its own; here only what the messages print
    (tmp / "d.json").write_text(json.dumps(mutated(mutate)))
    assert cli.main(["validate", str(tmp / "d.json")]) == 2, name
edges = [
    {"material": {"E": 1e6}}, {"material": {"E": 1e13}}, {"twist": (360, -360)},
    {"edges": 6}, {"gravity": True, "material": {"rho": 1e5}, "twist": (0, 0)},
]
for k, top in enumerate(edges):
    top = dict(top)
    d = pair(edges=top.pop("edges", 10), twist=top.pop("twist", (20, -10)), **top)
    (tmp / "d.json").write_text(json.dumps(d))
    code = cli.main(["run", str(tmp / "d.json"), "--out", str(tmp / f"o{k}"), "--quiet"])
    assert code in (0, 2, 3), (k, code)
"""


def test_no_warning_reaches_stderr_for_the_corpus():
    """The corpus (exit 2) and designs at the input limits (solved, shell stage
    included) through `cli.main` in a process with Python's default warning filters:
    a numpy RuntimeWarning anywhere would be printed to stderr (the CLI once hid them
    all behind one global filter)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    r = subprocess.run(
        [sys.executable, "-c", CORPUS_STDERR, str(ROOT / "tests")],
        capture_output=True, text=True, timeout=900, env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Warning" not in r.stderr, r.stderr[-3000:]
    no_traceback(r)
