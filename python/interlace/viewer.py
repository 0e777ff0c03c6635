"""``interlace view DESIGN``: a live viewer in the browser (viser, served from this
machine: its web client ships inside the viser wheel, nothing is fetched).

The panels are drawn coloured by utilisation (the scale of :mod:`interlace.export`),
one stage at a time (a drop-down), beside the interlaced diagram and the numbers
(energies, peak utilisation, clearances). Each panel's end twists and each overlap's
offset and handle are controls; a change re-solves the rod stages warm-started from
the last state (:class:`LiveSolver`), the shell stage runs on a button.

Warm starts, per control:

* Stage I does not depend on any control: it is solved once.
* a twist: Stage II starts from the last Stage II state and turns the end frames from
  the old twists to the new ones (in steps of at most 30°, as a cold Stage II does);
  Stage III then starts from that Stage II state, as in :func:`interlace.solve`;
* an offset or a handle: Stage II is unchanged; the couplings are chosen on the Stage II
  shape (as in :func:`interlace.solve`) and Stage III starts from the last Stage III state.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .design import LIMITS, Design, Overlap, Panel, load, validate
from .errors import DesignError, SolveError
from .export import panel_meshes, utilisation_warnings, views
from .gltf import glb_bytes
from .result import Result, StageResult


class LiveSolver:
    """The rod stages of one design, re-solved warm after a change of twists, offsets or
    handles (anything else needs a new solver). Reads and calls the stages' own set-ups."""

    def __init__(self, design: Design, ipopt_options: dict[str, Any] | None = None) -> None:
        from .stages import Assembly, ipopt_solve

        self.options = ipopt_options
        self.asm = Assembly(design)
        self.design = design
        t0 = time.perf_counter()
        lb, ub = self.asm.setup_stage_one()
        self.stage_i = ipopt_solve(self.asm, "I", lb, ub, self.options, None)
        self.seconds_i = time.perf_counter() - t0
        self.x_i = self.asm.x.copy()
        self.x_ii: np.ndarray | None = None
        self.x_iii: np.ndarray | None = None
        self.stage_ii: StageResult | None = None
        self.stage_iii: StageResult | None = None
        self.result = self.solve(design)

    def solve(self, design: Design) -> Result:
        """The rod stages of ``design`` (same panels and geometry as the first), warm."""
        from .stages import ipopt_solve, stage_three, twist_continuation

        same = [(p.name, p.length, p.width, p.thickness, p.start, p.end, p.edges) for p in design.panels]
        if same != [
            (p.name, p.length, p.width, p.thickness, p.start, p.end, p.edges) for p in self.design.panels
        ]:
            raise ValueError("LiveSolver: only twists, offsets and handles may change")
        asm = self.asm
        t0 = time.perf_counter()
        twists_changed = self.x_ii is None or any(
            p.twist_deg != q.twist_deg for p, q in zip(design.panels, self.design.panels, strict=True)
        )
        previous = self.design
        asm.design = design
        try:
            if twists_changed:
                asm.x = (self.x_ii if self.x_ii is not None else self.x_i).copy()
                lb, ub = asm.setup_clamped(twist=True)
                stage_ii = twist_continuation(asm, lb, ub, self.options, None)
                x_ii, warm = asm.x.copy(), None
            else:
                assert self.stage_ii is not None and self.x_ii is not None
                stage_ii, x_ii, warm = self.stage_ii, self.x_ii, self.x_iii
            t1 = time.perf_counter()
            asm.x = x_ii.copy()
            lb, ub = asm.setup_stage_three()
            if warm is not None:  # on from the last Stage III: its equilibrium followed
                asm.x = warm.copy()
                stage_iii = ipopt_solve(asm, "III", lb, ub, self.options, None)
            else:  # as `interlace run` solves it
                stage_iii = stage_three(asm, lb, ub, self.options, None)
        except (SolveError, DesignError):
            asm.design = previous  # the last good state stays
            raise
        t2 = time.perf_counter()
        self.design, self.stage_ii, self.x_ii = design, stage_ii, x_ii
        self.stage_iii, self.x_iii = stage_iii, asm.x.copy()
        timings = {
            "I": self.seconds_i,
            "II": t1 - t0 if twists_changed else 0.0,
            "III": t2 - t1,
            "total": t2 - t0,
        }
        self.result = Result(design, {"I": self.stage_i, "II": stage_ii, "III": stage_iii}, timings=timings)
        return self.result

    def shell(self) -> Result:
        """The shell stage on the current Stage III state (where panels cross)."""
        from .result import ShellStage
        from .shell import run_shell_stage

        shell = ShellStage.from_dict(run_shell_stage(self.design, self.result.stages["III"], "auto", None))
        self.result = dataclasses.replace(self.result, shell=shell)
        return self.result


def _diagram_image(result: Result) -> np.ndarray:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .names import quiet_text
    from .plots import diagram

    with quiet_text():
        fig = diagram(result)
        fig.set_dpi(70)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def numbers_markdown(result: Result, seconds: float | None = None) -> str:
    """The numbers shown beside the geometry."""
    lines = ["| stage | energy (J) |", "|---|---|"]
    lines += [f"| {s} | {st.energy['total']:.6g} |" for s, st in result.stages.items()]
    meshes = panel_meshes(result, "final")
    lines += ["", "| panel | utilisation (–) |", "|---|---|"]
    lines += [f"| {m.name} | {float(m.utilisation.max()):.3f} |" for m in meshes]
    if "III" in result.stages and result.stages["III"].overlaps:
        lines += ["", "| overlap | clearance (m) |", "|---|---|"]
        lines += [
            f"| {o['over']} > {o['under']} | {o['clearance']:.4f} |" for o in result.stages["III"].overlaps
        ]
    if result.shell is not None:
        lines += [
            "",
            f"shell stage: ran = {result.shell.get('ran')}, intersections {result.shell.get('intersections')}",
        ]
    for w in [*utilisation_warnings(result).values(), *result.warnings()]:
        lines += ["", f"warning: {w}"]
    if seconds is not None:
        lines += ["", f"solved in {seconds:.2f} s"]
    return "\n".join(lines)


def _check_host(host: str) -> None:
    """A DesignError unless this machine can listen on ``host``: viser tries the next port
    after any failure to bind, so a host name that resolves to no address (or to another
    machine's) made `interlace view` try ports for ever, silently."""
    import socket

    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as s:
            s.bind(address)
    except OSError as e:
        raise DesignError("--host", f"{host!r}: cannot listen there ({e.strerror or e})", host) from None


class Viewer:
    """The viser server with the scene and the controls of one design."""

    def __init__(self, design: Design, host: str = "127.0.0.1", port: int = 8080) -> None:
        import viser

        _check_host(host)
        self.lock = threading.Lock()
        self.solver = LiveSolver(design)
        self.solves = 1  # solves done (for tests and the status line)
        self.server = viser.ViserServer(host=host, port=port, label="interlace", verbose=False)
        self.server.scene.set_up_direction("+z")
        # Look at the whole structure from the figures' camera direction (south-east, above).
        pts = np.concatenate([p.vertices for p in self.result.stages["III"].panels])
        centre, size = 0.5 * (pts.min(0) + pts.max(0)), float(np.ptp(pts, axis=0).max())
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + size * np.array([0.9, -0.25, 0.6]))
        self.server.scene.add_grid(
            "/ground",
            width=1.3 * size,
            height=1.3 * size,
            position=(centre[0], centre[1], float(pts[:, 2].min())),
        )
        gui = self.server.gui
        self.status = gui.add_markdown("ready")
        self.stage = gui.add_dropdown("stage", options=tuple(views(self.result)), initial_value="final")
        self.stage.on_update(lambda _: self.draw())
        self.shell_button = gui.add_button("run the shell stage")
        self.shell_button.on_click(lambda _: self._run(self.solver.shell, "shell stage"))
        self.numbers = gui.add_markdown(numbers_markdown(self.result))
        self.twists: list[tuple[Any, Any]] = []
        # The sliders span what a design may hold (a value outside a slider's range is
        # refused by viser): twists of one turn per end, offsets up to twice the design's.
        turn = float(LIMITS["twist_deg"])
        with gui.add_folder("end twists (deg)"):
            for p in design.panels:
                a = gui.add_slider(f"{p.name} start", -turn, turn, 1.0, float(p.twist_deg[0]))
                b = gui.add_slider(f"{p.name} end", -turn, turn, 1.0, float(p.twist_deg[1]))
                a.on_update(self._changed)
                b.on_update(self._changed)
                self.twists.append((a, b))
        self.offsets: list[Any] = []
        self.handles: list[Any] = []
        with gui.add_folder("overlaps"):
            for j, o in enumerate(design.overlaps):
                off = gui.add_slider(
                    f"{j}: {o.over} > {o.under} offset (m)",
                    0.005,
                    max(1.0, 2.0 * float(o.offset)),
                    0.005,
                    float(o.offset),
                )
                h = gui.add_vector3(f"{j}: handle (m)", np.asarray(o.handle, dtype=float), step=0.05)
                off.on_update(self._changed)
                h.on_update(self._changed)
                self.offsets.append(off)
                self.handles.append(h)
        with gui.add_folder("interlaced diagram", expand_by_default=False):
            self.diagram = gui.add_image(_diagram_image(self.result), format="png")
        self.draw()

    @property
    def result(self) -> Result:
        return self.solver.result

    def design_from_controls(self) -> Design:
        d = self.solver.design
        panels: list[Panel] = [
            dataclasses.replace(p, twist_deg=(float(a.value), float(b.value)))
            for p, (a, b) in zip(d.panels, self.twists, strict=True)
        ]
        overlaps: list[Overlap] = [
            dataclasses.replace(
                o, offset=float(off.value), handle=(float(h.value[0]), float(h.value[1]), float(h.value[2]))
            )
            for o, off, h in zip(d.overlaps, self.offsets, self.handles, strict=True)
        ]
        return validate(dataclasses.replace(d, panels=tuple(panels), overlaps=tuple(overlaps)))

    def _changed(self, _: Any) -> None:
        self._run(lambda: self.solver.solve(self.design_from_controls()), "rod stages")

    def _run(self, job: Callable[[], Result], what: str) -> None:
        with self.lock:
            self.status.content = f"solving: {what}…"
            t0 = time.perf_counter()
            try:
                job()
            except (DesignError, SolveError) as e:
                self.status.content = f"**{what} failed**, showing the last good state: {e}"
                return
            seconds = time.perf_counter() - t0
            self.solves += 1
            options = tuple(views(self.result))
            self.stage.options = options
            if self.stage.value not in options:
                self.stage.value = "final"
            self.numbers.content = numbers_markdown(self.result, seconds)
            self.diagram.image = _diagram_image(self.result)
            self.draw()
            self.status.content = f"{what}: done in {seconds:.2f} s"

    def draw(self) -> None:
        """The current view's panels (one GLB, coloured by utilisation) and centrelines."""
        view = self.stage.value
        meshes = panel_meshes(self.result, view)
        self.glb = glb_bytes(self.result, view, meshes, upright=False)
        self.server.scene.add_glb("/panels", self.glb)
        for m in meshes:
            pts = m.centreline
            self.server.scene.add_line_segments(
                f"/centrelines/{m.name}",
                np.stack([pts[:-1], pts[1:]], axis=1),
                colors=(40, 40, 40),
                thickness=1.5,
                thickness_units="screen",
            )

    def stop(self) -> None:
        self.server.stop()


def run_viewer(path: str, host: str = "127.0.0.1", port: int = 8080, edges: int | None = None) -> int:
    """``interlace view``: serve until Ctrl-C."""
    import sys

    design = load(path)
    if edges is not None:
        design = design.with_edges(edges)
    viewer = Viewer(design, host, port)
    print(
        f"interlace: viewer on http://{host}:{viewer.server.get_port()} (loopback only unless --host; Ctrl-C stops)",
        file=sys.stderr,
    )
    try:
        while True:
            time.sleep(3600)
    finally:
        viewer.stop()
