"""`interlace serve`: the Hops protocol on 127.0.0.1 — component metadata on GET, a solve
on POST, outputs decoded with rhino3dm and checked against a local solve."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import numpy as np
import pytest
import rhino3dm as r3
from export_case import crossing, site

import interlace
from interlace.export import panel_meshes
from interlace.serve import serve_in_thread


@pytest.fixture(scope="module")
def url():
    server, thread = serve_in_thread("127.0.0.1", 0)
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()
    thread.join(timeout=10)


def _tree(name: str, kind: str, values: list) -> dict:
    """One Hops input: its values as Grasshopper sends them (JSON text per item)."""
    return {"ParamName": name, "InnerTree": {"{0}": [{"type": kind, "data": json.dumps(v)} for v in values]}}


def _post(url: str, path: str, values: list[dict]) -> tuple[int, dict]:
    body = json.dumps({"pointer": path, "values": values}).encode()
    req = urllib.request.Request(url + path, data=body, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=600) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def _outputs(doc: dict) -> dict[str, list]:
    return {v["ParamName"]: [json.loads(item["data"]) for item in v["InnerTree"]["0"]] for v in doc["values"]}


def test_get_lists_the_components_with_their_inputs_and_outputs(url):
    with urllib.request.urlopen(url + "/", timeout=60) as r:
        comps = {c["Uri"]: c for c in json.loads(r.read())}
    assert set(comps) == {"/interlace", "/interlace_lines"}
    assert [i["Name"] for i in comps["/interlace"]["Inputs"]] == ["Design", "Stages", "Shell"]
    assert [o["Name"] for o in comps["/interlace"]["Outputs"]] == [
        "Centrelines",
        "Meshes",
        "Energies",
        "Reactions",
        "Utilisation",
        "Result",
    ]


def test_post_a_design_returns_the_solved_geometry_and_numbers(url):
    design = crossing()
    status, doc = _post(
        url,
        "/interlace",
        [
            _tree("Design", "System.String", [design.to_json()]),
            _tree("Stages", "System.String", ["I,II,III"]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert status == 200, doc
    out = _outputs(doc)
    local = interlace.solve(design, shell="never")
    curves = [r3.CommonObject.Decode(c) for c in out["Centrelines"]]
    assert len(curves) == 2
    for curve, state in zip(curves, local.final.panels, strict=True):
        pts = np.array([[p.X, p.Y, p.Z] for p in (curve.Point(i) for i in range(curve.PointCount))])
        assert np.allclose(pts, state.vertices, atol=1e-9)
    meshes = [r3.CommonObject.Decode(m) for m in out["Meshes"]]
    assert [len(m.Vertices) for m in meshes] == [len(m.vertices) for m in panel_meshes(local, "final")]
    assert out["Energies"] == pytest.approx(
        [local.stages[s].energy["total"] for s in ("I", "II", "III")], rel=1e-9
    )
    forces = [[v["X"], v["Y"], v["Z"]] for v in out["Reactions"]]
    expected = [r[end]["force"] for r in local.final.reactions for end in ("start", "end")]
    assert np.allclose(forces, expected, rtol=1e-6, atol=1e-6)
    assert out["Utilisation"] == pytest.approx(
        [m.utilisation.max() for m in panel_meshes(local, "final")], rel=1e-9
    )
    result = json.loads(out["Result"][0])
    assert result["stages"]["III"]["overlaps"][0]["distance"] == pytest.approx(0.2, abs=1e-8)


def test_post_lines_builds_the_panels_from_their_chords(url):
    lines = [
        {"From": {"X": 0, "Y": 0, "Z": 0}, "To": {"X": 6, "Y": 0, "Z": 0}},
        {"From": {"X": 3, "Y": -3, "Z": 0}, "To": {"X": 3, "Y": 3, "Z": 0}},
    ]
    overlaps = [{"over": "P1", "under": "P2", "handle": [3, 0, 2.3], "offset": 0.2}]
    status, doc = _post(
        url,
        "/interlace_lines",
        [
            _tree("Lines", "Rhino.Geometry.Line", lines),
            _tree("LengthRatio", "System.Double", [8.0 / 6.0]),
            _tree("Width", "System.Double", [0.24]),
            _tree("Thickness", "System.Double", [0.015]),
            _tree("Edges", "System.Int32", [16]),
            _tree("TwistStart", "System.Double", [0.0]),
            _tree("TwistEnd", "System.Double", [0.0]),
            _tree("Overlaps", "System.String", [json.dumps(overlaps)]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert status == 200, doc
    result = json.loads(_outputs(doc)["Result"][0])
    assert [p["length"] for p in result["design"]["panels"]] == pytest.approx([8.0, 8.0])
    assert [p["name"] for p in result["design"]["panels"]] == ["P1", "P2"]
    assert result["stages"]["III"]["overlaps"][0]["distance"] == pytest.approx(0.2, abs=1e-8)


def test_a_bad_design_comes_back_as_a_hops_error_naming_the_field(url):
    bad = json.loads(crossing().to_json())
    bad["panels"][1]["thickness"] = -1
    status, doc = _post(
        url,
        "/interlace",
        [
            _tree("Design", "System.String", [json.dumps(bad)]),
            _tree("Stages", "System.String", ["I"]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert status == 500
    assert any("panels[1].thickness: -1 is not allowed: must be > 0" in e for e in doc["errors"])
    # The message alone: ghhops-server appended the handler's traceback to it.
    assert doc["errors"] == ["panels[1].thickness: -1 is not allowed: must be > 0"]


def test_bad_stages_lines_and_json_come_back_as_their_message_alone(url):
    design = crossing().to_json()
    status, doc = _post(
        url,
        "/interlace",
        [
            _tree("Design", "System.String", [design]),
            _tree("Stages", "System.String", ["II"]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert (status, doc["errors"]) == (500, ["stages: ['II']: stages run in order from I (I; I,II; I,II,III)"])
    status, doc = _post(
        url,
        "/interlace",
        [
            _tree("Design", "System.String", ["{"]),
            _tree("Stages", "System.String", ["I"]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert status == 500 and doc["errors"][0].startswith("Design: not valid JSON")
    lines = [{"From": {"X": 0, "Y": 0, "Z": 0}, "To": {"X": 6, "Y": 0, "Z": 0}}]
    status, doc = _post(
        url,
        "/interlace_lines",
        [
            _tree("Lines", "Rhino.Geometry.Line", lines),
            _tree("LengthRatio", "System.Double", [0.5]),  # shorter than its span
            _tree("Width", "System.Double", [0.24]),
            _tree("Thickness", "System.Double", [0.015]),
            _tree("Edges", "System.Int32", [16]),
            _tree("TwistStart", "System.Double", [0.0]),
            _tree("TwistEnd", "System.Double", [0.0]),
            _tree("Overlaps", "System.String", ["[]"]),
            _tree("Shell", "System.String", ["never"]),
        ],
    )
    assert status == 500 and len(doc["errors"]) == 1, doc
    assert doc["errors"][0].startswith("panels[0].end: span |end − start| = 6 m must be shorter than length 3 m")
    assert "File " not in doc["errors"][0]


def test_interlace_serve_answers_on_loopback():
    import socket
    import subprocess
    import sys
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "interlace", "serve", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/interlace", timeout=5) as r:
                    assert json.loads(r.read())["Name"] == "interlace"
                    break
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, "the server did not come up"
                time.sleep(0.3)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_meshes_in_site_coordinates_keep_their_width():
    # rhino3dm's Vertices.Add holds single precision: 0.5 m steps at a northing of 5e6 m.
    from interlace.serve import outputs

    result = site()
    _, surfaces, *_ = outputs(result)
    for mesh, m in zip(surfaces, panel_meshes(result, "final"), strict=True):
        v = np.array([[p.X, p.Y, p.Z] for p in mesh.Vertices.ToPoint3dArray()])
        assert np.abs(v - m.vertices).max() < 1e-9


@pytest.mark.parametrize("how", ["in use", "no such host", "no such port"])
def test_interlace_serve_where_it_cannot_listen_is_exit_2(how):
    # Was "internal error: OSError: [Errno 98] Address already in use", exit 1.
    import socket
    import subprocess
    import sys

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        args = {
            "in use": ["--port", str(port)],
            "no such host": ["--host", "256.1.1.1", "--port", "0"],
            "no such port": ["--port", "70000"],
        }[how]
        r = subprocess.run(
            [sys.executable, "-m", "interlace", "serve", *args], capture_output=True, text=True, timeout=120
        )
    assert r.returncode == 2, r.stderr
    assert "internal error" not in r.stderr
    assert ("cannot listen on" in r.stderr) if how != "no such port" else ("'70000' is not a port" in r.stderr)
