"""`interlace view`: the viser viewer on 127.0.0.1, driven as a browser drives it — a
websocket client speaking viser's wire protocol turns a control; the server re-solves
warm and sends new geometry and numbers, which match a cold solve of the changed design."""

from __future__ import annotations

import dataclasses
import time
import urllib.request

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from export_case import crossing
from websockets.sync.client import connect

import interlace
from interlace.viewer import LiveSolver, Viewer


class Client:
    """A minimal viser client: decodes the server's frames, sends GUI updates."""

    def __init__(self, port: int) -> None:
        self.ws = connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None
        )
        self.messages: list[dict] = []
        # A browser reports its camera first; the server registers the client then.
        camera = {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [8.0, -8.0, 6.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 1000.0,
            "image_height": 720,
            "image_width": 1280,
            "look_at": [3.0, 0.0, 1.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
        self.ws.send(msgspec.msgpack.encode(camera))

    def pump(self, until, timeout: float = 120.0) -> dict:
        """Reads frames until a message satisfies ``until``; returns it."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                raw = self.ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
            inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + packed], max_output_size=size)
            for m in msgspec.msgpack.decode(inner)["messages"]:
                self.messages.append(m)
                if until(m):
                    return m
        raise AssertionError("the server did not send what was expected")

    def gui(self, kind: str, label: str) -> dict:
        return next(m for m in self.messages if m["type"] == kind and m["props"]["label"] == label)

    def set(self, uuid: str, value) -> None:
        self.ws.send(
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
        )


@pytest.fixture(scope="module")
def viewer():
    v = Viewer(crossing(), host="127.0.0.1", port=0)
    yield v
    v.stop()


def _glb(m: dict) -> bytes:
    return bytes(m["props"]["glb_data"])


def test_the_web_client_is_served_from_the_wheel(viewer):
    with urllib.request.urlopen(f"http://127.0.0.1:{viewer.server.get_port()}/", timeout=30) as r:
        page = r.read().decode()
    assert "<html" in page and "https://" not in page  # nothing to fetch from the network


def test_turning_a_twist_resolves_warm_and_sends_new_geometry_and_numbers(viewer):
    client = Client(viewer.server.get_port())
    try:
        client.pump(lambda m: m["type"] == "ReplayDoneMessage")  # the scene and GUI so far
        first = next(m for m in client.messages if m["type"] == "GlbMessage" and m["name"] == "/panels")
        numbers = next(
            m
            for m in client.messages
            if m["type"] == "GuiMarkdownMessage" and "energy (J)" in m["props"]["_markdown"]
        )
        before = viewer.result
        solves = viewer.solves
        sent = len(client.messages)
        client.set(client.gui("GuiSliderMessage", "A start")["uuid"], 30.0)
        # The numbers are updated first, then the geometry is drawn.
        glb = client.pump(
            lambda m: m["type"] == "GlbMessage" and m["name"] == "/panels" and _glb(m) != _glb(first)
        )
        shown = [
            m["updates"]["_markdown"]
            for m in client.messages[sent:]
            if m["type"] == "GuiUpdateMessage"
            and m["uuid"] == numbers["uuid"]
            and "_markdown" in m["updates"]
        ]
    finally:
        client.ws.close()
    assert viewer.solves == solves + 1
    assert viewer.solver.design.panels[0].twist_deg == (30.0, -10.0)
    # Warm from the last state, the same equilibrium as a cold solve of the new design.
    cold = interlace.solve(viewer.solver.design, shell="never")
    for s in ("I", "II", "III"):
        assert viewer.result.stages[s].energy["total"] == pytest.approx(
            cold.stages[s].energy["total"], rel=1e-7
        )
    moved = np.abs(
        viewer.result.stages["III"].panels[0].vertices - before.stages["III"].panels[0].vertices
    ).max()
    assert moved > 1e-3
    # What the client got is this state: its GLB and its numbers.
    assert _glb(glb) == viewer.glb
    total = cold.stages["III"].energy["total"]
    assert len(shown) == 1 and shown[0] != numbers["props"]["_markdown"]
    assert f"| III | {total:.6g} |" in shown[0]


def test_an_offset_keeps_stage_ii_and_warm_starts_stage_iii():
    solver = LiveSolver(crossing())
    stage_ii = solver.result.stages["II"]
    d = solver.design
    changed = dataclasses.replace(d, overlaps=(dataclasses.replace(d.overlaps[0], offset=0.3),))
    warm = solver.solve(changed)
    assert warm.stages["II"] is stage_ii  # not re-solved
    assert warm.stages["III"].overlaps[0]["distance"] == pytest.approx(0.3, abs=1e-8)
    cold = interlace.solve(changed, shell="never")
    assert warm.stages["III"].energy["total"] == pytest.approx(cold.stages["III"].energy["total"], rel=1e-7)
    with pytest.raises(ValueError, match="only twists, offsets and handles"):
        solver.solve(
            dataclasses.replace(d, panels=(dataclasses.replace(d.panels[0], width=0.3), d.panels[1]))
        )


def test_the_shell_button_runs_the_shell_stage(viewer):
    viewer.shell_button.value = True  # a click, as the client sends it
    deadline = time.monotonic() + 120
    while viewer.result.shell is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert viewer.result.shell is not None and "intersections" in viewer.result.shell
    assert "shell stage" in viewer.numbers.content


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_interlace_view_serves_on_loopback(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "crossing.json"
    path.write_text(crossing().to_json())
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "interlace", "view", str(path), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    assert r.status == 200
                    break
            except OSError:
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() < deadline, "the viewer did not come up"
                time.sleep(0.3)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_the_controls_span_every_twist_and_offset_a_design_may_hold():
    # A design may twist an end by up to one turn and offset an overlap by more than 1 m;
    # the sliders were fixed at ±180° and 0.005-1 m, and viser refused the initial value
    # (`interlace view` ended with an internal error).
    d = crossing().with_panel("A", twist_deg=(270.0, -10.0)).with_overlap(0, offset=1.2)
    v = Viewer(d, host="127.0.0.1", port=0)
    try:
        assert v.twists[0][0].value == 270.0 and v.twists[0][0].min <= -360.0 and v.twists[0][0].max >= 360.0
        assert v.offsets[0].value == pytest.approx(1.2) and v.offsets[0].max >= 2.0
        assert v.design_from_controls() == d
    finally:
        v.stop()


def test_interlace_view_of_a_design_whose_stage_iii_fails_is_exit_3(tmp_path):
    # The first solve's SolveError reached the CLI's last line of defence: "internal
    # error: SolveError ... (run with --debug for a traceback)", exit 1.
    import subprocess
    import sys

    d = crossing().with_overlap(0, kind="vertical", offset=7.0)  # 7 m apart: no shape reaches it
    path = tmp_path / "far.json"
    path.write_text(d.to_json())
    r = subprocess.run(
        [sys.executable, "-m", "interlace", "view", str(path), "--port", str(_free_port())],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 3, r.stderr
    assert r.stderr.strip().startswith("error: stage III failed: IPOPT status")
    assert "internal error" not in r.stderr


def test_a_host_this_machine_cannot_listen_on_is_a_design_error_at_once():
    # viser tries the next port after any failure to bind: `interlace view --host
    # 256.1.1.1` tried ports for ever without a word.
    for host in ("256.1.1.1", "8.8.8.8"):
        t0 = time.monotonic()
        with pytest.raises(interlace.DesignError, match=f"--host: '{host}': cannot listen there"):
            Viewer(crossing(), host=host, port=0)
        assert time.monotonic() - t0 < 30
