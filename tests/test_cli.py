"""The command line: exit codes, messages, result.json's fixed field names."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import panel

import interlace
from interlace.design import schema


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "interlace", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture
def pair_file(tmp_path):
    doc = {
        "panels": [
            panel("A", 8.0, (0, 0, 0), (6, 0, 0), 16, (20, -10)),
            panel("B", 8.0, (3, -3, 0), (3, 3, 0), 16, (-20, -10)),
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
    }
    path = tmp_path / "pair.json"
    path.write_text(json.dumps(doc))
    return path


def test_version():
    r = run("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"interlace {interlace.__version__}"


def test_schema_prints_the_schema():
    r = run("schema")
    assert r.returncode == 0
    assert json.loads(r.stdout) == schema()


def test_validate_ok_and_bad(pair_file, tmp_path):
    r = run("validate", pair_file)
    assert r.returncode == 0 and "ok — 2 panels, 1 overlaps" in r.stdout
    bad = json.loads(pair_file.read_text())
    bad["panels"][1]["thickness"] = -1
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(bad))
    r = run("validate", p)
    assert r.returncode == 2
    assert r.stderr == "error: panels[1].thickness: -1 is not allowed: must be > 0\n"
    r = run("validate", tmp_path / "missing.json")
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_run_writes_result_json_with_the_fixed_fields(pair_file, tmp_path):
    out = tmp_path / "out"
    r = run("run", pair_file, "--out", out, "--ipopt", "tol=1e-10", "--ipopt", "max_iter=500")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "result.json").read_text())
    for s in ("I", "II", "III"):
        st = doc["stages"][s]
        for p in st["panels"]:
            assert len(p["vertices"]) == 17 and len(p["vertices"][0]) == 3
            assert len(p["theta"]) == 16
            assert len(p["m1"]) == 16 and len(p["m2"][0]) == 3
        assert set(st["energy"]) >= {"bend", "twist", "total"}
        assert st["max_constraint_violation"] < 1e-8
        assert set(st["ipopt"]) >= {"status", "message", "iterations", "seconds"}
        assert st["ipopt"]["status"] in (0, 1)
        assert len(st["reactions"]) == 2 and len(st["reactions"][0]["start"]["force"]) == 3
    ov = doc["stages"]["III"]["overlaps"][0]
    assert ov["distance"] == pytest.approx(0.2, abs=1e-8)
    assert "clearance" in ov
    assert (out / "meshes" / "III.glb").is_file()
    assert not list(tmp_path.glob(".out.staging-*"))


def test_stages_option(pair_file, tmp_path):
    r = run("run", pair_file, "--out", tmp_path / "o", "--stages", "I", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    doc = json.loads((tmp_path / "o" / "result.json").read_text())
    assert set(doc["stages"]) == {"I"}


def test_bad_ipopt_options(pair_file, tmp_path):
    r = run("run", pair_file, "--out", tmp_path / "o", "--ipopt", "no_such_option=3")
    assert r.returncode == 2
    assert "ipopt option 'no_such_option': 3 was refused by IPOPT" in r.stderr
    r = run("run", pair_file, "--out", tmp_path / "o", "--ipopt", "tol")
    assert r.returncode == 2 and "'tol' is not KEY=VALUE" in r.stderr
    assert not (tmp_path / "o" / "result.json").exists()

def test_shell_always_without_stage_iii_is_refused(pair_file, tmp_path):
    # --stages I,II --shell always ran without a shell stage, exit 0: the flag did nothing.
    r = run("run", pair_file, "--out", tmp_path / "o", "--stages", "I,II", "--shell", "always")
    assert r.returncode == 2
    assert r.stderr.strip() == "error: --shell: always needs stage III: --stages I,II ends before it (give --stages I,II,III)"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "1e400", "NaN"])
def test_a_non_finite_ipopt_number_is_refused(value):
    # IPOPT took tol=nan or tol=inf and the run went on as if no tolerance were given.
    from interlace.cli import parse_ipopt

    with pytest.raises(interlace.DesignError, match=f"--ipopt: 'tol={value}': {value} is not a finite number"):
        parse_ipopt([f"tol={value}"])
    assert parse_ipopt(["tol=1e-10", "mu_strategy=adaptive"]) == {"tol": 1e-10, "mu_strategy": "adaptive"}


def test_solver_failure_exit_3_keeps_last_iterate_and_no_result(pair_file, tmp_path):
    out = tmp_path / "o"
    r = run("run", pair_file, "--out", out, "--ipopt", "max_iter=1")
    assert r.returncode == 3
    assert "stage I failed: IPOPT status -1" in r.stderr and "max_iter" in r.stderr
    assert not (out / "result.json").exists()
    last = json.loads((out / "last_iterate_stage_I.json").read_text())
    assert last["status"] == -1 and len(last["last_iterate"]["panels"]) == 2


def test_ipopt_derivative_checker_through_the_cli(pair_file, tmp_path):
    # IPOPT's checker takes forward differences: on stiff panels it needs a point
    # off equilibrium and a step that balances truncation against round-off: here one
    # small entry is 4e-4 off at 1e-7 (truncation), another 2.9e-4 at 1e-8 (round-off);
    # at 2e-8 Stage III's largest forward-difference error is 1.2e-4 on some builds
    # (the kernel's round-off), above IPOPT's default 1e-4. A wrong sign or a missing term
    # is off by O(1); the exact derivatives' own checks are central differences in the
    # Rust and Python tests.
    r = run(
        "run",
        pair_file,
        "--out",
        tmp_path / "o",
        "--ipopt",
        "print_level=5",
        "--ipopt",
        "derivative_test=first-order",
        "--ipopt",
        "derivative_test_perturbation=2e-8",
        "--ipopt",
        "point_perturbation_radius=0.1",
        "--ipopt",
        "derivative_test_tol=1e-3",
    )
    assert r.returncode == 0, r.stderr
    # one check per IPOPT solve: Stages I-III, and the pilot model's I-III where Stage III
    # goes through it (its shape's own solve at these edges is Stage III's)
    from interlace.stages import needs_pilot

    solves = 6 if needs_pilot(interlace.load(pair_file)) else 3
    assert r.stdout.count("Starting derivative checker for first derivatives") == solves
    assert r.stdout.count("No errors detected by derivative checker.") == solves


def test_report_rerenders_without_solving(pair_file, tmp_path):
    out = tmp_path / "o"
    assert run("run", pair_file, "--out", out, "--quiet").returncode == 0
    before = (out / "report.json").read_text()
    (out / "report.md").unlink()
    import shutil

    shutil.rmtree(out / "figures")
    r = run("report", out)
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").is_file() and (out / "figures" / "diagram.png").is_file()
    assert (out / "report.json").read_text() == before
    r = run("report", tmp_path / "empty")
    assert r.returncode == 2 and "has no result.json" in r.stderr


def test_names_the_font_cannot_show_draw_without_a_screen_of_warnings(tmp_path):
    # CJK, an emoji and a 100-character name: matplotlib warned "Glyph ... missing from
    # font" and "Tight layout not applied" at every draw, ~25 warnings with source lines.
    doc = {
        "name": "名前 🌲",
        "panels": [
            panel("板 1", 5.0, (0, 0, 0), (4, 0, 0), 12),
            panel("🌲", 5.0, (0, 1, 0), (4, 1, 0), 12),
            panel("a" * 100, 5.0, (0, 2, 0), (4, 2, 0), 12),
        ],
    }
    path = tmp_path / "names.json"
    path.write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")
    out = tmp_path / "o"
    for r in (run("run", path, "--out", out, "--quiet", "--shell", "never"), run("report", out)):
        assert r.returncode == 0, r.stderr
        assert "Warning" not in r.stderr, r.stderr
    assert (out / "figures" / "panel_板_1.png").is_file()
    assert "| 板 1 |" in (out / "report.md").read_text(encoding="utf-8")
