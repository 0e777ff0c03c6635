"""The exports through the command line: `interlace run` writes the .3dm, GLB and DXF
files beside the others, `--scale` draws the SVG sheets, `run - --json` pipes."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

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
