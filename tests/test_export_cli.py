"""The exports through the command line: `interlace run` writes the .3dm, GLB and DXF
files beside the others, `--scale` draws the SVG sheets, `run - --json` pipes."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from export_case import crossing

SVG = "{http://www.w3.org/2000/svg}"


def run(*args, stdin: str | None = None):
    return subprocess.run(
        [sys.executable, "-m", "interlace", *map(str, args)],
        capture_output=True,
        text=True,
        input=stdin,
        timeout=600,
    )


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("design") / "crossing.json"
    path.write_text(crossing().to_json())
    return path


def test_run_writes_3dm_glb_and_dxf_and_the_scale_of_the_svg(design_file, tmp_path):
    out = tmp_path / "out"
    r = run("run", design_file, "--out", out, "--quiet", "--scale", "10", "--shell", "never")
    assert r.returncode == 0, r.stderr
    for view in ("I", "II", "III", "final"):
        for ext in ("glb", "3dm", "ply"):
            assert (out / "meshes" / f"{view}.{ext}").is_file()
    for name in ("A", "B"):
        assert (out / "fabrication" / f"{name}.dxf").is_file()
        root = ET.parse(out / "fabrication" / f"{name}.svg").getroot()
        assert float(root.find(f".//{SVG}rect[@id='outline']").get("width")) == pytest.approx(800.0)
    # `report` re-draws the sheets at another scale without solving.
    r = run("report", out, "--scale", "1")
    assert r.returncode == 0, r.stderr
    root = ET.parse(out / "fabrication" / "A.svg").getroot()
    assert float(root.find(f".//{SVG}rect[@id='outline']").get("width")) == pytest.approx(8000.0)


@pytest.mark.parametrize("bad", ["0", "-2", "x", "inf"])
def test_bad_scale_is_refused_with_exit_2(design_file, tmp_path, bad):
    r = run("run", design_file, "--out", tmp_path / "o", "--scale", bad)
    assert r.returncode == 2
    assert f"argument --scale: {bad!r} is not a number > 0" in r.stderr
    assert not (tmp_path / "o").exists()


def test_run_reads_stdin_and_writes_the_result_json_on_stdout(tmp_path):
    text = crossing().to_json()
    r = run("run", "-", "--json", "--shell", "never", "--quiet", stdin=text)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # stdout is the JSON and nothing else
    assert set(doc["stages"]) == {"I", "II", "III"}
    assert doc["design"]["panels"][0]["name"] == "A"
    # The same numbers as a run to a directory.
    out = tmp_path / "o"
    assert run("run", "-", "--out", out, "--shell", "never", "--quiet", stdin=text).returncode == 0
    saved = json.loads((out / "result.json").read_text(encoding="utf-8"))
    for s in ("I", "II", "III"):
        assert doc["stages"][s]["energy"]["total"] == pytest.approx(
            saved["stages"][s]["energy"]["total"], rel=1e-9
        )
        got, want = doc["stages"][s]["panels"][1]["vertices"], saved["stages"][s]["panels"][1]["vertices"]
        assert np.allclose(got, want, atol=1e-9)


def test_run_from_stdin_refuses_bad_json_and_bad_designs_with_exit_2():
    r = run("run", "-", "--json", stdin="{not json")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("error: -: not valid JSON")
    bad = json.loads(crossing().to_json())
    bad["panels"][0]["width"] = -1
    r = run("run", "-", "--json", stdin=json.dumps(bad))
    assert r.returncode == 2 and r.stdout == ""
    assert "panels[0].width: -1" in r.stderr
    r = run("run", "-", stdin=crossing().to_json())
    assert r.returncode == 2 and "--out: is required with a design on standard input (or --json)" in r.stderr
