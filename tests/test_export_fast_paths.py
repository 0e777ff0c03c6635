"""The faster output paths write what the plain ones would: the PLY written with numpy
read back by trimesh, the .3dm meshes' vertices, the stage renders drawn over one kept
background against each figure drawn whole, ``final`` sharing its meshes with the view
it repeats, the panel figures drawn on one figure, and write_outputs' jobs: in order,
timed per group, shared by two processes writing what one writes, the first error
raised with nothing left behind."""

from __future__ import annotations

import io

import numpy as np
import pytest
import rhino3dm as r3
import trimesh
from export_case import rods, shelled, site
from matplotlib.image import imread

from interlace import output, plots
from interlace.export import panel_meshes, utilisation_rgb, view_meshes, views
from interlace.output import write_outputs
from interlace.ply import write_ply
from interlace.report import STAGE_TITLES
from interlace.rhino import RhinoMeshes, build_3dm


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_ply_reads_back_as_the_meshes(case, tmp_path):
    result = rods() if case == "rods" else shelled()
    meshes = panel_meshes(result, "final")
    write_ply(meshes, tmp_path / "final.ply")
    got = trimesh.load(tmp_path / "final.ply", process=False)
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    assert np.allclose(got.vertices, np.concatenate([m.vertices for m in meshes]), atol=1e-6)
    assert np.array_equal(got.faces, np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)]))
    assert np.allclose(got.vertex_normals, np.concatenate([m.normals for m in meshes]), atol=1e-6)
    rgb = np.round(np.concatenate([utilisation_rgb(m.utilisation) for m in meshes]) * 255)
    assert np.array_equal(got.visual.vertex_colors[:, :3], rgb)
    assert np.all(got.visual.vertex_colors[:, 3] == 255)
    panel = got.metadata["_ply_raw"]["face"]["data"]["panel"].ravel()
    assert np.array_equal(panel, np.concatenate([np.full(len(m.faces), k) for k, m in enumerate(meshes)]))


def test_ply_and_3dm_in_site_coordinates_hold_doubles(tmp_path):
    # Single precision steps 0.5 m at a northing of 5e6 m: the panels' width was lost
    # (every vertex of a strip on one line). There the PLY's x y z and Rhino's vertices
    # are doubles; near the origin they stay floats (tests above).
    result = site()
    meshes = panel_meshes(result, "final")
    write_ply(meshes, tmp_path / "final.ply")
    got = trimesh.load(tmp_path / "final.ply", process=False)
    assert np.abs(got.vertices - np.concatenate([m.vertices for m in meshes])).max() < 1e-9
    assert b"property double x" in (tmp_path / "final.ply").read_bytes()[:400]
    f = build_3dm(result, "final", meshes)
    objs = {o.Attributes.Name: o.Geometry for o in f.Objects}
    for m in meshes:
        g = objs[f"{m.name} mid-surface"]
        v = np.array([[p.X, p.Y, p.Z] for p in g.Vertices.ToPoint3dArray()])
        assert np.abs(v - m.vertices).max() < 1e-9
        assert np.ptp(v[:, 1], axis=0) > 0.2  # B runs along y; A's width is across it
        solid = objs[f"{m.name} solid"]
        assert solid.IsClosed


def test_3dm_mesh_vertices_faces_normals_colours():
    result = shelled()
    meshes = panel_meshes(result, "shell")
    f = build_3dm(result, "shell", meshes)
    objs = {o.Attributes.Name: o.Geometry for o in f.Objects}
    for m in meshes:
        g = objs[f"{m.name} mid-surface"]
        v = np.array([[p.X, p.Y, p.Z] for p in (g.Vertices[i] for i in range(len(g.Vertices)))])
        assert np.array_equal(v, m.vertices.astype(np.float32))  # Rhino's single precision
        assert np.array_equal([tuple(g.Faces[i])[:3] for i in range(g.Faces.Count)], m.faces)
        n = np.array([[p.X, p.Y, p.Z] for p in (g.Normals[i] for i in range(len(g.Normals)))])
        assert np.allclose(n, m.normals, atol=1e-6)
        assert g.VertexColors.Count == len(m.vertices)
        assert not g.Vertices.UseDoublePrecisionVertices  # the copy whose write is slow, dropped
        solid = objs[f"{m.name} solid"]
        assert solid.IsClosed and len(solid.Vertices) == 2 * len(m.vertices)


def test_final_view_shares_the_meshes_of_the_view_it_repeats():
    for result, same in ((rods(), "III"), (shelled(), "shell")):
        by_view = view_meshes(result)
        assert list(by_view) == views(result)
        assert by_view["final"] is by_view[same]
        for a, b in zip(by_view["final"], panel_meshes(result, "final"), strict=True):
            assert a.name == b.name and np.array_equal(a.vertices, b.vertices)
            assert np.array_equal(a.utilisation, b.utilisation) and np.array_equal(a.normals, b.normals)
    # One conversion per panel mesh, reused for the repeated view.
    built = RhinoMeshes()
    by_view = view_meshes(shelled())
    first = [built.get(m) for m in by_view["shell"]]
    again = [built.get(m) for m in by_view["final"]]
    assert all(a[0] is b[0] and a[1] is b[1] for a, b in zip(first, again, strict=True))


def _pixels(fig) -> np.ndarray:
    """A figure's RGB pixels as savefig writes them (opaque: the PNG writer drops alpha)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    buf.seek(0)
    rgba = imread(buf)
    assert np.all(rgba[..., 3] == 1.0)
    return rgba[..., :3]


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_stage_renders_are_the_whole_figures_pixel_for_pixel(case, tmp_path):
    result = rods() if case == "rods" else shelled()
    plots.write_figures(result, tmp_path)
    scenes = {s: plots._rod_scene(result, s) for s in result.stages}
    final, caption = plots.final_scene(result)
    limits = plots._limits([*scenes.values(), final])
    for s, scene in scenes.items():
        whole = _pixels(plots.render(result, scene, limits, s, f"stage {s}: {STAGE_TITLES.get(s, s)}"))
        assert np.array_equal(imread(tmp_path / f"stage_{s}.png"), whole), s
    whole = _pixels(plots.render(result, final, limits, "final", f"final geometry ({caption})"))
    assert np.array_equal(imread(tmp_path / "final.png"), whole)
    # A wrong background (another camera) would not match: the comparison can fail.
    other = plots.render(result, final, limits, "final", f"final geometry ({caption})")
    other.axes[0].view_init(elev=plots.ELEV + 10, azim=plots.AZIM)
    assert not np.array_equal(imread(tmp_path / "final.png"), _pixels(other))


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_utilisation_on_the_renders_figure_is_the_new_figure_pixel_for_pixel(case, tmp_path):
    result = rods() if case == "rods" else shelled()
    renders = plots.write_renders(result, tmp_path)
    _, final, caption, limits = plots._scenes(result)
    meshes = panel_meshes(result, "final")
    drawn_on = plots.utilisation_figure(result, final, limits, caption, meshes, renders)
    assert drawn_on is renders.fig and renders.ax is None  # it did take the renders' figure
    new = plots.utilisation_figure(result, final, limits, caption, meshes)
    assert np.array_equal(_pixels(drawn_on), _pixels(new))
    # Used up: the renders cannot draw on it again.
    with pytest.raises(AssertionError, match="taken"):
        renders.write(plots.PngWriter(), tmp_path / "x.png", result, final, "final", "x")
    # The comparison can fail: the figure as the renders left it, zoomed as a render.
    renders = plots.write_renders(result, tmp_path)
    other = plots.utilisation_figure(result, final, limits, caption, meshes, renders)
    other.axes[0].set_box_aspect(np.ptp(limits, axis=1), zoom=0.98)
    assert not np.array_equal(_pixels(other), _pixels(new))


@pytest.mark.parametrize("fork", [False, True])
def test_write_outputs_reports_each_group_of_files(tmp_path, monkeypatch, fork):
    monkeypatch.setattr(output, "_forking", lambda: fork)
    timings: dict[str, float] = {}
    out = write_outputs(rods(), tmp_path / "out", timings=timings)
    groups = {"result.json", "meshes", "report", "fabrication", "swap"}
    groups |= {"figures: diagram", "figures: renders", "figures: utilisation", "figures: panels", "figures: png"}
    assert set(timings) == groups | ({"figures: wait"} if fork else set())
    assert all(t >= 0 for t in timings.values())
    assert (out / "figures" / "panel_A.png").is_file() and (out / "meshes" / "final.3dm").is_file()
    f = r3.File3dm.Read(str(out / "meshes" / "final.3dm"))
    assert {o.Attributes.GetUserString("stage") for o in f.Objects} == {"final"}


def test_two_processes_write_the_files_one_writes(tmp_path, monkeypatch):
    # Every file but the .3dm and .dxf (which hold their time of writing) byte for byte.
    result = shelled()
    for fork in (False, True):
        monkeypatch.setattr(output, "_forking", lambda fork=fork: fork)
        write_outputs(result, tmp_path / str(fork))
    one, two = tmp_path / "False", tmp_path / "True"
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert len([f for f in files if f.suffix == ".png"]) == 4 + 2 + len(result.design.panels)
    for f in files:
        if f.suffix not in (".3dm", ".dxf"):
            assert (one / f).read_bytes() == (two / f).read_bytes(), f


def test_jobs_run_in_order_with_summed_timings():
    done: list[int] = []
    todo = [("a", lambda: done.append(0)), ("b", lambda: done.append(1)), ("a", lambda: done.append(2))]
    timings: dict[str, float] = {}
    output._run(todo, timings)
    assert done == [0, 1, 2]
    assert set(timings) == {"a", "b"} and all(t >= 0 for t in timings.values())


class Broken(Exception):
    pass


@pytest.mark.parametrize("fork", [False, True])
def test_a_failing_job_stops_the_run_and_leaves_nothing(tmp_path, monkeypatch, fork):
    def fail(*args: object, **kwargs: object) -> None:
        raise Broken("the utilisation figure failed")

    monkeypatch.setattr(output, "_forking", lambda: fork)
    monkeypatch.setattr(plots, "write_utilisation", fail)
    timings: dict[str, float] = {}
    with pytest.raises(Broken, match="the utilisation figure failed"):
        write_outputs(rods(), tmp_path / "out", timings=timings)
    if not fork:  # one process: the jobs after it (the panels and renders came before it) did not run
        assert "figures: utilisation" in timings
        assert not {"figures: diagram", "meshes", "fabrication"} & set(timings)
    assert list(tmp_path.iterdir()) == []  # no output folder, no staging folder


def test_a_second_process_only_where_two_cpus_are_free(monkeypatch):
    import os

    cpus = len(os.sched_getaffinity(0))
    assert output._running_elsewhere() >= 0  # this machine's /proc/loadavg, read
    monkeypatch.delenv("INTERLACE_OUTPUT_FORK", raising=False)
    monkeypatch.setattr(output, "_running_elsewhere", lambda: 0)
    assert output._forking() == (cpus >= 2)
    monkeypatch.setattr(output, "_running_elsewhere", lambda: cpus - 1)  # a busy machine
    assert not output._forking()
    monkeypatch.setenv("INTERLACE_OUTPUT_FORK", "1")  # asked for: busy or not
    assert output._forking() == (cpus >= 2)
    monkeypatch.setenv("INTERLACE_OUTPUT_FORK", "0")
    monkeypatch.setattr(output, "_running_elsewhere", lambda: 0)
    assert not output._forking()
    # Never beside another Python thread (its locks would stay held in the child).
    import threading

    monkeypatch.setenv("INTERLACE_OUTPUT_FORK", "1")
    assert output._forking() == (cpus >= 2)
    seen: list[bool] = []
    other = threading.Thread(target=lambda: seen.append(output._forking()))
    other.start()
    other.join()
    assert seen == [False]  # not from a thread but the main one
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not output._forking()  # not while another thread runs
    finally:
        stop.set()
        other.join()


def test_the_collector_is_restored_after_the_outputs(tmp_path):
    import gc

    before, frozen = gc.get_threshold(), gc.get_freeze_count()
    seen: list[tuple[tuple[int, int, int], int]] = []

    def job() -> None:
        seen.append((gc.get_threshold(), gc.get_freeze_count()))

    output._run_jobs([("x", job)], output._Figures(), None)
    assert seen[0][0] == (20000, 10, 10) and seen[0][1] > frozen  # while writing
    assert gc.get_threshold() == before and gc.get_freeze_count() == frozen
    with pytest.raises(Broken):
        output._run_jobs([("x", lambda: (_ for _ in ()).throw(Broken("x")))], output._Figures(), None)
    assert gc.get_threshold() == before and gc.get_freeze_count() == frozen


def _wait_for(path, seconds: float = 60.0) -> None:
    import time

    end = time.monotonic() + seconds
    while not path.exists():
        assert time.monotonic() < end, f"{path} never appeared"
        time.sleep(0.01)


def _failing_in_the_child(tmp_path, error: Exception):
    """A job that raises ``error`` in the forked child: whichever of two such jobs this
    process takes first, it waits there until the child has taken the other."""
    import os

    here, marker = os.getpid(), tmp_path / "child took a job"

    def job() -> None:
        if os.getpid() == here:
            _wait_for(marker)
        else:
            marker.touch()
            raise error

    return job


def test_the_second_process_takes_jobs_and_its_error_is_raised_here(tmp_path, monkeypatch):
    monkeypatch.setattr(output, "_forking", lambda: True)
    job = _failing_in_the_child(tmp_path, Broken("failed in the child"))
    timings: dict[str, float] = {}
    with pytest.raises(Broken, match="failed in the child") as caught:
        output._run_jobs([("x", job), ("x", job)], output._Figures(), timings)
    assert any("second process" in note and "Broken" in note for note in caught.value.__notes__)
    assert "figures: png" in timings


class Unpicklable(Exception):
    def __init__(self, what: str, *, where: str) -> None:
        super().__init__(f"{what} in {where}")


def test_an_error_of_the_child_that_does_not_pickle_comes_as_its_text(tmp_path, monkeypatch):
    monkeypatch.setattr(output, "_forking", lambda: True)
    job = _failing_in_the_child(tmp_path, Unpicklable("failed", where="the child"))

    with pytest.raises(RuntimeError, match="failed in the child"):
        output._run_jobs([("x", job), ("x", job)], output._Figures(), None)


def test_an_error_here_ends_the_second_process(tmp_path, monkeypatch):
    import os
    import time

    monkeypatch.setattr(output, "_forking", lambda: True)
    here, started, finished = os.getpid(), tmp_path / "started", tmp_path / "finished"

    def job() -> None:
        if os.getpid() == here:
            _wait_for(started)
            raise Broken("failed here")
        started.touch()
        time.sleep(30)  # ended by the parent long before
        finished.touch()

    with pytest.raises(Broken, match="failed here"):
        output._run_jobs([("x", job), ("x", job)], output._Figures(), None)
    assert started.exists() and not finished.exists()


def test_panel_figures_on_one_sheet_are_the_new_figures_pixel_for_pixel():
    result = shelled()
    sheet = plots._PanelSheet()
    for k in [0, 1, 0]:  # again after the other panel: nothing of it stays
        assert np.array_equal(_pixels(sheet.figure(result, k)), _pixels(plots.panel_figure(result, k))), k
    # The comparison can fail: the other panel's figure differs.
    assert not np.array_equal(_pixels(sheet.figure(result, 1)), _pixels(plots.panel_figure(result, 0)))


def test_panel_sheet_keeps_the_x_axes_per_x_range_with_the_pixels_of_the_new_figures():
    # The sheet draws the page, the axes' faces and x axes once per x range and the rest
    # of each panel over them: the pixels of each panel's figure drawn whole.
    import dataclasses

    result = shelled()
    sheet = plots._PanelSheet()

    def drawn(r, k: int) -> np.ndarray:
        return np.asarray(sheet.draw(r, k).buffer_rgba())[..., :3].copy()

    def new(r, k: int) -> np.ndarray:
        return np.round(_pixels(plots.panel_figure(r, k)) * 255).astype(np.uint8)

    for k in [0, 1, 0]:  # the second and third over the kept x axes
        assert np.array_equal(drawn(result, k), new(result, k)), k
    # A panel of another length has x axes of its own (0 … 9 m, not 0 … 8 m).
    panels = list(result.design.panels)
    panels[1] = dataclasses.replace(panels[1], length=9.0)
    longer = dataclasses.replace(result, design=dataclasses.replace(result.design, panels=tuple(panels)))
    assert np.array_equal(drawn(longer, 1), new(longer, 1))
    # The check can fail: the 8 m panel's x axes kept under the 9 m panel differ.
    drawn(result, 0)
    assert sheet._background is not None
    sheet.figure(longer, 1)
    key = (tuple(sheet.axes[-1].get_xlim()), sheet.axes[-1].get_xlabel())
    sheet._background = (key, sheet._background[1])
    assert not np.array_equal(drawn(longer, 1), new(longer, 1))


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_panel_figures_fixed_layout_keeps_everything_on_the_page(case):
    # The panel axes sit at fixed positions (no tight_layout): every label, tick label
    # and legend must still lie inside the figure, and the four axes must not overlap.
    result = rods() if case == "rods" else shelled()
    for k in range(len(result.design.panels)):
        fig = plots.panel_figure(result, k)
        renderer = fig.canvas.get_renderer()
        box, page = fig.get_tightbbox(renderer), fig.bbox_inches
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, (k, box)
        boxes = [a.get_tightbbox(renderer) for a in fig.axes]
        for upper, lower in zip(boxes, boxes[1:], strict=False):
            assert lower.y1 <= upper.y0 + 1.0, k  # px: each axes' labels clear of the next


def test_png_bytes_read_back_as_the_pixels_with_dpi_and_software():
    from PIL import Image

    rng = np.random.default_rng(3)
    rgba = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    img = Image.open(io.BytesIO(plots.png_bytes(rgba, 150.0)))
    assert img.mode == "RGB" and img.size == (53, 37)  # opaque: no alpha channel written
    assert np.array_equal(np.asarray(img), rgba[..., :3])
    assert img.info["dpi"] == pytest.approx((150.0, 150.0), abs=0.02)
    assert img.info["Software"].startswith("Matplotlib version")
    rgba[5, 7, 3] = 10  # one pixel not opaque: RGBA kept
    data = plots.png_bytes(rgba, 72.0)
    img = Image.open(io.BytesIO(data))
    assert img.mode == "RGBA" and np.array_equal(np.asarray(img), rgba)
    Image.open(io.BytesIO(data)).verify()  # chunk CRCs


def test_png_writer_writes_what_the_canvas_shows_and_raises_a_failed_write(tmp_path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5), dpi=100)
    FigureCanvasAgg(fig)
    fig.add_subplot().plot([0, 1], [1, 0])
    with plots.PngWriter() as png:
        png.save(fig, tmp_path / "a.png")
        png.write(fig.canvas, tmp_path / "b.png", (10, 20, 110, 70))
    shown = np.asarray(fig.canvas.buffer_rgba())[..., :3]

    def read(name: str) -> np.ndarray:
        return np.round(imread(tmp_path / name) * 255).astype(np.uint8)

    assert np.array_equal(read("a.png"), shown)
    assert np.array_equal(read("b.png"), shown[20:70, 10:110])
    png = plots.PngWriter()
    png.save(fig, tmp_path / "no such folder" / "c.png")
    with pytest.raises(FileNotFoundError):
        png.close()


def test_diagram_is_the_tight_crop_of_one_draw(tmp_path, monkeypatch):
    result = rods()
    plots.write_diagram(result, tmp_path)
    got = imread(tmp_path / "diagram.png")
    tight = io.BytesIO()
    plots.diagram(result).savefig(tight, format="png", bbox_inches="tight")
    tight.seek(0)
    want = imread(tight)[..., :3]
    assert got.shape == want.shape  # the size savefig gives it
    h, w = min(got.shape[0], want.shape[0]) - 20, min(got.shape[1], want.shape[1]) - 20

    def differing(dy: int, dx: int) -> float:
        """The share of pixels that differ, ``got`` shifted by (dy, dx) px against ``want``."""
        return float(np.mean(np.abs(got[10 + dy : 10 + dy + h, 10 + dx : 10 + dx + w] - want[10 : 10 + h, 10 : 10 + w]) > 0.1))

    # The same picture: at the best shift of at most a pixel, nearly every pixel the same
    # (and the check can fail: ten pixels off, it does).
    assert min(differing(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)) < 0.01
    assert differing(10, 0) > 0.02
    # A crop box past the figure's edge (a long legend): savefig's own tight crop.
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox

    monkeypatch.setattr(Figure, "get_tightbbox", lambda self, renderer=None: Bbox([[-1.0, -0.5], [9.5, 7.2]]))
    plots.write_diagram(result, tmp_path / "wide")
    assert imread(tmp_path / "wide" / "diagram.png").shape[:2] == (round(7.9 * 150), round(10.7 * 150))


def _legend_figure(labels: list[str], kept: bool, left: float = 0.1) -> np.ndarray:
    """One axes with a line per label and its legend (upper right, translucent frame over
    the data): drawn in place, or as the kept layer (plots._legend_layer); RGB 0–255."""
    fig = plots._figure((6.0, 4.0))
    ax = fig.add_axes((left, 0.1, 0.85, 0.85))
    x = np.linspace(0.0, 10.0, 200)
    for k, label in enumerate(labels):
        ax.plot(x, np.sin(x + k) * (k + 1), label=label)
    ax.grid(True, color="0.92", lw=0.6)
    if kept:
        plots._legend_layer(ax, *ax.get_legend_handles_labels(), fontsize=7, loc="upper right")
    else:
        ax.legend(fontsize=7, loc="upper right")
    return np.round(_pixels(fig) * 255).astype(int)


def test_a_kept_legend_is_the_legend_drawn_in_place():
    plots._LEGENDS.clear()
    labels = ["κ₂ weak axis", "twist rate τ (rad/m)", "f_m = 24 MPa"]
    fresh, kept = _legend_figure(labels, True), _legend_figure(labels, True)  # drawn, then from the cache
    assert np.array_equal(fresh, kept)  # which process drew it first changes nothing
    in_place = _legend_figure(labels, False)
    assert np.abs(kept - in_place).max() <= 2  # composited over the data: rounding only
    # The check can fail: with a line and its label fewer, the figure is far off.
    assert np.abs(_legend_figure(labels[:2], True) - in_place).max() > 100


def test_a_kept_legend_never_stands_in_for_another():
    # Other labels, or the same legend at another place: each drawn as it would be with
    # nothing kept, not as the legend kept before it.
    plots._LEGENDS.clear()
    first = _legend_figure(["σ weak axis", "f_m = 24 MPa"], True)
    for labels, left in ((["σ weak axis", "f_m = 30 MPa"], 0.1), (["σ weak axis", "f_m = 24 MPa"], 0.05)):
        after = _legend_figure(labels, True, left)
        plots._LEGENDS.clear()
        assert np.array_equal(after, _legend_figure(labels, True, left)), (labels, left)
        assert not np.array_equal(after, first)
        _legend_figure(["σ weak axis", "f_m = 24 MPa"], True)  # the first one kept again


def test_panel_sheet_keeps_no_legend_layer_of_the_panel_before():
    result = shelled()
    sheet = plots._PanelSheet()
    for k in [0, 1, 0]:
        fig = sheet.figure(result, k)
        # One legend layer an axes: the previous panel's were removed with its lines.
        assert [sum(isinstance(a, plots._Layer) for a in ax.artists) for ax in fig.axes] == [1, 1, 1, 1]


def test_panel_sheet_takes_each_results_own_connectors():
    # The sheet keeps one result's connectors for its panels: another result's panel
    # gets its own, as a new figure draws them (here: panel A's connector moved).
    import copy

    result = rods()
    other = copy.deepcopy(result)
    other.stages["III"].overlaps[0]["over_point"] = [4, 0.5]
    sheet = plots._PanelSheet()
    sheet.figure(result, 0)
    got = _pixels(sheet.figure(other, 0))
    assert np.array_equal(got, _pixels(plots.panel_figure(other, 0)))
    assert not np.array_equal(got, _pixels(plots.panel_figure(result, 0)))


def test_nearest_vertex_is_the_brute_force_argmin_across_blocks():
    from interlace.export import nearest_vertex

    rng = np.random.default_rng(7)
    line = np.cumsum(rng.normal(size=(300, 3)), axis=0)
    # More points than one block holds (1e6 pairs), some exactly on the line's vertices.
    points = np.concatenate([rng.normal(size=(4000, 3)) * 10.0, line[::7]])
    d = points[:, None, :] - line[None, :, :]
    want = np.argmin((d * d).sum(axis=2), axis=1)
    got = nearest_vertex(points, line)
    assert np.array_equal(got, want)
    assert np.array_equal(got[4000:], np.arange(0, 300, 7))
    assert not np.array_equal(nearest_vertex(points, line[::-1]), want)  # the check can fail
