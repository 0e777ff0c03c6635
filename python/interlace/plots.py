"""Figures of a run (PNG): the interlaced diagram, one render per stage, the utilisation
of the final geometry (isometric, plan, elevation) and per panel its curvature, moments
and stresses against arc length.

Drawn with matplotlib's object API (``Figure`` + Agg), never pyplot, so no display or
global state is touched. All 3D renders share one camera and one set of axis limits,
so the stage pictures can be flipped through like the paper's figures (b)–(e).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox, IdentityTransform
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from mpl_toolkits.mplot3d.axes3d import Axes3D
from mpl_toolkits.mplot3d.proj3d import proj_transform

from .export import (
    SHELL_MOVE_LIMIT,
    UTILISATION_CMAP,
    PanelMesh,
    panel_meshes,
    shell_meshes,
    stage_meshes,
    utilisation_norm,
    utilisation_warnings,
)
from .fabrication import Connector, connectors, sheet_names
from .names import plot_text
from .report import STAGE_TITLES
from .result import Result
from .stages import overlap_point, point_position

DPI = 150
RENDER_SIZE = (9.0, 6.5)  # in; every 3D render has the same pixel size
ELEV, AZIM = 24.0, -58.0  # the one camera (degrees)
LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

Scene = list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]  # (name, points, faces, centreline)


def _figure(size: tuple[float, float]) -> Figure:
    """A figure on its Agg canvas from the start: ``tight_layout`` and the final draw then
    share one renderer (and its cache of text extents) instead of making one each."""
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _title(result: Result) -> str:
    return plot_text(result.design.name) or "interlace design"


def _panel_colours(n: int) -> np.ndarray:
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return np.array([cmap(k % cmap.N)[:3] for k in range(n)])


# -- the interlaced diagram ---------------------------------------------------------------


def diagram(result: Result) -> Figure:
    """Plan view as the paper's figures (a): panels as lines numbered at both ends, each
    crossing labelled with its order; the over panel is drawn unbroken over the under one."""
    design = result.design
    colours = _panel_colours(len(design.panels))
    fig = _figure((8.0, 7.0))
    ax = fig.add_subplot()
    ends = np.array([[p.start[:2], p.end[:2]] for p in design.panels])
    extent = float(np.ptp(ends.reshape(-1, 2), axis=0).max()) or 1.0
    for k in range(len(design.panels)):
        a, b = ends[k]
        ax.plot(*zip(a, b, strict=True), color=colours[k], lw=2.5, solid_capstyle="round", zorder=2)
        ax.plot(*ends[k].T, "k^", ms=7, zorder=6)
        d = (b - a) / np.linalg.norm(b - a)
        for point, sign in ((a, -1.0), (b, 1.0)):
            tx, ty = point + sign * 0.045 * extent * d
            ax.text(
                float(tx),
                float(ty),
                str(k + 1),
                ha="center",
                va="center",
                fontsize=9,
                fontweight="bold",
                color=colours[k],
                bbox={"boxstyle": "circle,pad=0.25", "fc": "white", "ec": colours[k], "lw": 1.2},
                zorder=7,
            )
    for o in design.overlaps:
        k = design.panel_index(o.over)
        a, b = ends[k]
        h = np.asarray(o.handle[:2])
        # The over panel's line near the crossing, redrawn on a white halo (a knot diagram's gap).
        d = (b - a) / np.linalg.norm(b - a)
        c = a + np.clip((h - a) @ d, 0.0, np.linalg.norm(b - a)) * d
        seg = np.array([c - 0.03 * extent * d, c + 0.03 * extent * d])
        ax.plot(*seg.T, color="white", lw=9, solid_capstyle="butt", zorder=3)
        ax.plot(*seg.T, color=colours[k], lw=2.5, solid_capstyle="butt", zorder=4)
        label = f"{o.under} ↔ {o.over}" if o.kind == "proximity" else f"{o.over} > {o.under}"
        ax.annotate(
            label,
            xy=(float(h[0]), float(h[1])),
            xytext=(7, 7),
            textcoords="offset points",
            fontsize=8,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "lw": 0.6, "alpha": 0.9},
            zorder=8,
        )
    handles = [Line2D([], [], color=colours[k], lw=2.5) for k in range(len(design.panels))]
    labels = [f"{k + 1}  {plot_text(p.name)}" for k, p in enumerate(design.panels)]
    ax.legend(handles, labels, title="panel", loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.set_aspect("equal")
    ax.margins(0.1)
    ax.grid(True, color="0.92", lw=0.6)
    ax.set_axisbelow(True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{_title(result)} — interlaced diagram (plan view)", y=1.0)
    kinds = {o.kind == "proximity" for o in design.overlaps}
    key = [
        *(["A > B: panel A passes over panel B at that crossing"] if False in kinds else []),
        *(["A ↔ B: proximity coupling"] if True in kinds else []),
        "▲ supports",
    ]
    ax.text(
        0.0,
        -0.1,
        "; ".join(key),
        transform=ax.transAxes,
        fontsize=8,
        color="0.3",
        va="top",
    )
    fig.tight_layout()
    return fig


# -- 3D renders ----------------------------------------------------------------------------


def _rod_scene(result: Result, stage: str) -> Scene:
    return [
        (name, v, f, state.vertices)
        for (name, v, f), state in zip(stage_meshes(result, stage), result.stages[stage].panels, strict=True)
    ]


def final_scene(result: Result) -> tuple[Scene, str]:
    """The final geometry and a caption: the shell stage's meshes when it ran, else the
    last rod stage."""
    last = result.final.name
    meshes = shell_meshes(result)
    if meshes is None:
        return _rod_scene(result, last), f"= stage {last}"
    scene = [(name, v, f, c) for (name, v, f), c in zip(meshes, result.final_vertices(), strict=True)]
    return scene, "after the shell stage"


def _limits(scenes: list[Scene]) -> np.ndarray:
    pts = np.concatenate([p for scene in scenes for _, p, _, _ in scene])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.04 * float((hi - lo).max())
    # No margin below: the floor of the box is the ground the supports stand on.
    return np.stack([lo - [pad, pad, 0.0], hi + pad], axis=1)


def _shaded(rgb: np.ndarray, pts: np.ndarray, faces: np.ndarray, ambient: float) -> np.ndarray:
    """Face colours under a two-sided directional light (a thin panel has no inside)."""
    tri = pts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    lam = np.abs(n @ LIGHT)
    shaded: np.ndarray = np.clip(np.broadcast_to(rgb, (len(faces), 3)) * (ambient + (1 - ambient) * lam)[:, None], 0, 1)
    return shaded


def _axes(fig: Figure, limits: np.ndarray) -> Axes3D:
    ax: Axes3D = fig.add_axes((-0.02, 0.0, 0.88, 0.9), projection="3d", computed_zorder=False)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_zlim(*limits[2])
    ax.set_box_aspect(np.ptp(limits, axis=1), zoom=0.98)  # equal scale on x, y and z
    ax.view_init(elev=ELEV, azim=AZIM)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((0.97, 0.97, 0.97, 1.0))
    return ax


def _draw(ax: Axes3D, scene: Scene, face_rgb: list[np.ndarray], ambient: float) -> None:
    z0 = ax.get_zlim()[0]
    # Shadows: the plan of each centreline on the ground. One collection for all, drawn
    # as ``ax.plot`` draws each (projecting caps, round joins): one artist, not one a panel.
    shadows = [np.column_stack([line[:, :2], np.full(len(line), z0)]) for *_, line in scene]
    ax.add_collection3d(_lines3d(shadows, colors="0.78", linewidths=1.2, zorder=1), autolim=False)
    tris = np.concatenate([pts[faces] for _, pts, faces, _ in scene])
    colours = np.concatenate(
        [_shaded(rgb, pts, faces, ambient) for (_, pts, faces, _), rgb in zip(scene, face_rgb, strict=True)]
    )
    # One artist for all panels, so faces are depth-sorted across panels.
    ax.add_artist(_Faces(tris, colours, zorder=2))
    supports = np.array([line[[0, -1]] for _, _, _, line in scene]).reshape(-1, 3)
    ax.scatter(*supports.T, marker="^", s=40, color="k", depthshade=False, zorder=4)


class _Faces(Artist):
    """Triangles ``tris`` (F, 3, 3) of one flat colour each (``rgb`` (F, 3) or RGBA
    (F, 4)), drawn far to near in one renderer call: ``draw_gouraud_triangles`` with a
    face's colour at its three corners. A Poly3DCollection made a path object per face
    (~15 k on the utilisation figure) and stroked each face's edge in its colour to hide
    the antialiasing seams between neighbours; Agg widens each Gouraud triangle by half
    a pixel instead, so neighbours overlap and no seam shows.

    In a 3D axes (``plane`` None) the faces are projected by the axes' camera and drawn
    by their corners' mean depth, far first, as Poly3DCollection sorts them. In a 2D axes
    ``plane`` names the two coordinates drawn and ``depth`` the order (smallest first)."""

    def __init__(
        self,
        tris: np.ndarray,
        rgb: np.ndarray,
        zorder: float,
        plane: tuple[int, int] | None = None,
        depth: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        self.tris, self.plane = tris, plane
        rgba = np.ones((len(rgb), 4))
        rgba[:, : np.shape(rgb)[1]] = rgb
        self.rgba = rgba
        self.order = np.argsort(depth) if plane is not None and depth is not None else None
        self.set_zorder(zorder)

    def corners(self) -> tuple[np.ndarray, np.ndarray]:
        """Each face's corners in display pixels (F, 3, 2) and the order they are drawn in."""
        ax, t = cast(Any, self.axes), self.tris
        if self.plane is None:
            xs, ys, zs = proj_transform(t[..., 0].ravel(), t[..., 1].ravel(), t[..., 2].ravel(), ax.get_proj())
            order = np.argsort(np.reshape(zs, (-1, 3)).mean(axis=1))[::-1]  # as Poly3DCollection sorts
            xy = np.column_stack([xs, ys])
        else:
            order = self.order if self.order is not None else np.arange(len(t))
            xy = t[:, :, list(self.plane)].reshape(-1, 2)
        return self.get_transform().transform(xy).reshape(-1, 3, 2), order

    def draw(self, renderer: Any) -> None:
        if not self.get_visible() or not len(self.tris):
            return
        xy, order = self.corners()
        gc = renderer.new_gc()
        if self.get_clip_on():
            gc.set_clip_rectangle(self.get_clip_box())
            gc.set_clip_path(self.get_clip_path())
        colours = np.repeat(self.rgba[order][:, None, :], 3, axis=1)
        renderer.draw_gouraud_triangles(gc, xy[order], colours, IdentityTransform())
        gc.restore()
        self.stale = False


def _connectors(ax: Axes3D, result: Result, scene: Scene, stage: str) -> None:
    """Stage II: the points Stage III couples (the paper's highlighted vertices);
    later: the connectors as segments between the coupled points."""
    if "III" not in result.stages:
        return
    st = result.stages["III"]
    design = result.design

    def at(name: str, role: str, o: dict[str, Any]) -> np.ndarray:
        # The coupled point (edge, s) on a rod stage's centreline; after the shell stage,
        # the point of the shell's (finer) middle row nearest its Stage III position.
        k = design.panel_index(name)
        line = scene[k][3]
        point = overlap_point(o, role, design.panels[k].edges)
        if len(line) == design.panels[k].edges + 1:
            at_point: np.ndarray = point_position(line, point)
            return at_point
        target = point_position(st.panels[k].vertices, point)
        nearest: np.ndarray = line[np.argmin(np.linalg.norm(line - target, axis=1))]
        return nearest

    pairs = [np.stack([at(o["over"], "over", o), at(o["under"], "under", o)]) for o in st.overlaps]
    if not pairs:
        return
    # One artist for all the overlaps (was one each).
    if stage == "II":
        ax.scatter(*np.concatenate(pairs).T, s=22, color="crimson", depthshade=False, zorder=5)
    else:
        ax.add_collection3d(_lines3d(pairs, colors="k", linewidths=2.0, zorder=5), autolim=False)


def _lines3d(lines: list[np.ndarray], **kwargs: Any) -> Line3DCollection:
    """Polylines as one collection, drawn as ``Axes3D.plot`` draws lines: projecting caps,
    round joins (a collection's own defaults are butt caps)."""
    return Line3DCollection(lines, capstyle="projecting", joinstyle="round", **kwargs)


def _legend(ax: Axes3D, result: Result, colours: np.ndarray) -> None:
    names = [plot_text(p.name) for p in result.design.panels]
    if len(names) > 20:
        return
    handles = [Line2D([], [], color=c, lw=6) for c in colours]
    _legend_layer(ax, handles, names, loc="upper left", fontsize=8, ncol=1 + len(names) // 8, frameon=False)


def _fill_render(fig: Figure, ax: Axes3D, result: Result, scene: Scene, stage: str, caption: str) -> None:
    """A 3D render's own artists (everything but the empty axes) on ``fig`` and ``ax``."""
    colours = _panel_colours(len(scene))
    _draw(ax, scene, list(colours), ambient=0.35)
    if stage != "I":
        _connectors(ax, result, scene, stage)
    _legend(ax, result, colours)
    top = max(float(line[:, 2].max()) for *_, line in scene)
    fig.suptitle(f"{_title(result)} — {caption}", fontsize=13, x=0.45, y=0.96)
    fig.text(0.45, 0.905, f"highest centreline point z = {top:.3f} m", ha="center", fontsize=9, color="0.3")


def render(result: Result, scene: Scene, limits: np.ndarray, stage: str, caption: str) -> Figure:
    fig = _figure(RENDER_SIZE)
    _fill_render(fig, _axes(fig, limits), result, scene, stage, caption)
    return fig


class _Renders:
    """The stage and final renders, drawn on one figure. Their axes (panes, grid, ticks,
    labels: one camera and one set of limits for all) are drawn once and kept as pixels;
    each render restores those pixels and draws only its own artists over them, in the
    order ``Figure.draw`` does (the axes' children by zorder, then the figure's texts),
    so the pixels are those of drawing each figure whole, at ~40 % of the cost."""

    def __init__(self, limits: np.ndarray) -> None:
        self.limits = limits
        self.fig = _figure(RENDER_SIZE)
        self.ax: Axes3D | None = _axes(self.fig, limits)  # None once the utilisation figure took it
        canvas: Any = self.fig.canvas  # FigureCanvasAgg, whose methods are untyped
        canvas.draw()
        self.canvas = canvas
        self.background = canvas.copy_from_bbox(self.fig.bbox)

    def write(self, png: PngWriter, path: Path, result: Result, scene: Scene, stage: str, caption: str) -> None:
        from matplotlib.collections import Collection
        from matplotlib.patches import Patch

        fig, ax = self.fig, self.ax
        assert ax is not None, "the utilisation figure has taken the renders' figure"
        _fill_render(fig, ax, result, scene, stage, caption)
        self.canvas.restore_region(self.background)
        renderer = self.canvas.get_renderer()
        # What Axes3D.draw does after the axes (computed_zorder=False): project, then draw
        # the children and the legend sorted by zorder (a stable sort, as there).
        for a in ax._children:
            if isinstance(a, Collection | Patch) and a.get_visible():
                cast(Any, a).do_3d_projection()  # the 3D collections' and patches' own
        own = [*ax._children, *([ax.legend_] if ax.legend_ is not None else [])]
        for a in sorted(own, key=lambda a: a.get_zorder()):
            a.draw(renderer)
        for t in sorted(fig.texts, key=lambda t: t.get_zorder()):
            t.draw(renderer)
        png.write(self.canvas, path)
        for a in own:
            a.remove()  # the lines, collections and the legend's layer
        for t in list(fig.texts):
            t.remove()
        vars(fig)["_suptitle"] = None  # removed above: the next suptitle() makes a new one


def _utilisation_faces(meshes: list[PanelMesh]) -> tuple[np.ndarray, np.ndarray]:
    """All triangles (F, 3, 3) of a view and each one's utilisation (its vertices' mean)."""
    tris = np.concatenate([m.vertices[m.faces] for m in meshes])
    u = np.concatenate([m.utilisation[m.faces].mean(axis=1) for m in meshes])
    return tris, u


def _projection(ax: Axes, tris: np.ndarray, colours: np.ndarray, axes: tuple[int, int], depth: np.ndarray) -> None:
    """A 2D view: faces drawn far to near (painter's order) in true scale."""
    ax.add_artist(_Faces(tris, colours, zorder=1, plane=axes, depth=depth))
    xy = tris[:, :, list(axes)].reshape(-1, 2)  # the data limits: the corners' extremes
    ax.update_datalim([xy.min(axis=0), xy.max(axis=0)])
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.grid(True, color="0.92", lw=0.6)
    ax.set_axisbelow(True)


def utilisation_ticks(vmax: float) -> list[float]:
    """Colour-bar ticks: 0, 0.5 and 1 below the limit, three steps above it, the top one
    the peak itself (a tick outside the scale breaks matplotlib's two-slope axis)."""
    return [0.0, 0.5, *np.linspace(1.0, vmax, 4).tolist()]


UTILISATION_3D = (0.0, 0.02, 0.58, 0.86)  # the utilisation figure's 3D axes, on the figure


def utilisation_figure(
    result: Result,
    scene: Scene,
    limits: np.ndarray,
    caption: str,
    meshes: list[PanelMesh] | None = None,
    renders: _Renders | None = None,
) -> Figure:
    """The final geometry coloured by the governing utilisation max(bending, torsion):
    isometric, plan and elevation, on a colour scale that diverges at 1.0 (the limit).
    ``meshes``: ``panel_meshes(result, "final")``, if already built. ``renders``: the
    renders' figure of the same limits, once they are written, to draw on: its 3D axes
    (the same camera, limits, labels and figure size) moved and zoomed to this figure's
    place, so that its axes and ticks are not made again (~35 ms); the same pixels as a
    new figure's. That figure is then this one's (the renders cannot use it after)."""
    meshes = meshes if meshes is not None else panel_meshes(result, "final")
    tris, u = _utilisation_faces(meshes)
    top = max(float(m.utilisation.max()) for m in meshes)
    norm = utilisation_norm(top)
    cmap = colormaps[UTILISATION_CMAP]
    ax: Axes3D
    if renders is not None and renders.ax is not None and np.array_equal(renders.limits, limits):
        fig, ax = renders.fig, renders.ax
        renders.ax = None  # used up
        ax.set_position(UTILISATION_3D)
        ax.set_box_aspect(np.ptp(limits, axis=1), zoom=0.95)
    else:
        fig = _figure(RENDER_SIZE)
        ax = fig.add_axes(UTILISATION_3D, projection="3d", computed_zorder=False)
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_zlim(*limits[2])
        ax.set_box_aspect(np.ptp(limits, axis=1), zoom=0.95)
        ax.view_init(elev=ELEV, azim=AZIM)
        for axis, label in zip((ax.xaxis, ax.yaxis, ax.zaxis), ("x (m)", "y (m)", "z (m)"), strict=True):
            axis.set_pane_color((0.97, 0.97, 0.97, 1.0))
            axis.set_label_text(label)
    face_rgb = [cmap(norm(m.utilisation[m.faces].mean(axis=1)))[:, :3] for m in meshes]
    _draw(ax, scene, face_rgb, ambient=0.6)
    colours = cmap(norm(u))
    plan = fig.add_axes((0.6, 0.55, 0.26, 0.32))
    _projection(plan, tris, colours, (0, 1), tris[:, :, 2].mean(axis=1))  # from above: low faces first
    plan.set_title("plan", fontsize=9, y=1.0)
    plan.set_xlabel("x (m)", fontsize=8)
    plan.set_ylabel("y (m)", fontsize=8)
    elev = fig.add_axes((0.6, 0.1, 0.26, 0.3))
    _projection(elev, tris, colours, (0, 2), tris[:, :, 1].mean(axis=1))  # from −y: far (large y) first
    elev.set_title("elevation, looking along +y", fontsize=9, y=1.0)
    elev.set_xlabel("x (m)", fontsize=8)
    elev.set_ylabel("z (m)", fontsize=8)
    for a in (plan, elev):
        a.tick_params(labelsize=7)
    cax = fig.add_axes((0.91, 0.16, 0.018, 0.6))
    bar = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
    bar.set_label("utilisation max(bending, torsion) (–); 1.0 = the strength")
    ticks = utilisation_ticks(float(norm.vmax if norm.vmax is not None else top))
    bar.set_ticks(ticks, labels=[f"{t:.2f}" for t in ticks])
    bar.ax.axhline(1.0, color="k", lw=1.5)
    k = int(np.argmax([m.utilisation.max() for m in meshes]))
    fig.suptitle(f"{_title(result)} — utilisation, final geometry ({caption})", fontsize=13, x=0.45, y=0.97)
    warnings = utilisation_warnings(result, "final")
    note = f"stresses of stage {result.final.name}; max {top:.3f} in {plot_text(meshes[k].name)}"
    if warnings:
        moved = ", ".join(plot_text(w) for w in warnings)
        note += f"\nwarning: the shell stage moved {moved} by more than {SHELL_MOVE_LIMIT} m; their utilisation is stage {result.final.name}'s"
    fig.text(
        0.45, 0.915, note, ha="center", va="center", fontsize=8.5, color="firebrick" if warnings else "0.3"
    )
    return fig


def panel_figure(result: Result, k: int) -> Figure:
    """One panel's curvature, bending moments, bending stresses and torsional shear against
    arc length in the last rod stage, with the strengths and the connectors marked."""
    fig = _figure(PANEL_SIZE)
    axes = list(fig.subplots(4, 1, sharex=True, gridspec_kw=PANEL_LAYOUT))
    _fill_panel(fig, axes, result, k, connectors(result)[result.design.panels[k].name])
    return fig


PANEL_SIZE = (8.0, 9.0)  # in
# Where tight_layout put the four axes on the case studies' panels, fixed (tight_layout
# cost ~15 % of a panel figure) with room for one more character of y tick labels.
PANEL_LAYOUT = {"left": 0.105, "right": 0.97, "bottom": 0.065, "top": 0.95, "hspace": 0.115}


class _PanelSheet:
    """The per-panel figures, drawn one after another on one figure. Between panels it
    goes back to a new figure's state — no lines, collections, texts or legend (layers), data limits reset,
    autoscaling on, colour cycles restarted — so each
    panel is drawn exactly as :func:`panel_figure` draws it (same pixels) without
    building four axes and their ticks again."""

    def __init__(self) -> None:
        self.fig = _figure(PANEL_SIZE)
        self.axes = list(self.fig.subplots(4, 1, sharex=True, gridspec_kw=PANEL_LAYOUT))
        self.used = False
        self._marks: tuple[Result, dict[str, list[Connector]]] | None = None
        self._background: tuple[tuple[Any, ...], Any] | None = None  # (x axes' key, pixels)

    def figure(self, result: Result, k: int) -> Figure:
        fig = self.fig
        if self.used:
            for a in self.axes:
                for artist in [*a.lines, *a.collections, *a.texts, *a.artists]:
                    artist.remove()
                if a.legend_ is not None:
                    a.legend_.remove()
                a.relim()
                a.set_autoscale_on(True)
                a.set_prop_cycle(None)
            for t in list(fig.texts):
                t.remove()
            vars(fig)["_suptitle"] = None
        self.used = True
        if self._marks is None or self._marks[0] is not result:  # all panels' connectors at once
            self._marks = (result, connectors(result))
        _fill_panel(fig, self.axes, result, k, self._marks[1][result.design.panels[k].name])
        return fig

    def draw(self, result: Result, k: int) -> Any:
        """Panel ``k``'s figure drawn on the sheet's canvas (returned): what does not
        change from panel to panel of one length — the page, the axes' faces and their
        x axes (grid lines, ticks, the bottom one's labels and label: ~30 % of a panel's
        drawing) — is drawn once per x range and kept as pixels; each panel draws the
        rest over them. The figure draws its axes one after another, and no axes'
        drawing reaches another's, so drawing every axes' face and x axis first, then
        everything else in the order the figure draws it, gives the same pixels (a
        test)."""
        fig = self.figure(result, k)
        canvas: Any = fig.canvas
        renderer = canvas.get_renderer()
        key = (tuple(self.axes[-1].get_xlim()), self.axes[-1].get_xlabel())
        if self._background is None or self._background[0] != key:
            renderer.clear()
            with self._showing(background=True):
                fig.draw(renderer)
            self._background = (key, canvas.copy_from_bbox(fig.bbox))
        else:
            canvas.restore_region(self._background[1])
        with self._showing(background=False):
            fig.draw(renderer)
        return canvas

    @contextlib.contextmanager
    def _showing(self, background: bool) -> Iterator[None]:
        """Only the kept part (``background``: the page, the axes' faces and x axes) or
        only the rest visible while the figure draws; every artist's visibility
        restored after."""
        kept: list[Artist] = [self.fig.patch]
        rest: list[Artist] = [*self.fig.texts]
        for a in self.axes:
            kept += [a.patch, a.xaxis]
            rest += [a.yaxis, *a.spines.values(), *a.get_children()]
        rest = [r for r in rest if all(r is not x for x in kept)]
        hide = rest if background else kept
        was = [h.get_visible() for h in hide]
        for h in hide:
            h.set_visible(False)
        try:
            yield
        finally:
            for h, v in zip(hide, was, strict=True):
                h.set_visible(v)


def _fill_panel(fig: Figure, axes: list[Axes], result: Result, k: int, marks: list[Connector]) -> None:
    """Panel ``k``'s figure on ``fig`` and its four ``axes``; ``marks``: its connectors."""
    from ._core import section_stiffness

    panel, state = result.design.panels[k], result.final.panels[k]
    m = panel.material
    b11, b22, _, _ = section_stiffness(m.E, m.nu, panel.width, panel.thickness, m.torsion)
    s = np.arange(1, panel.edges) * panel.edge_length  # interior vertices
    kappa = state.curvature
    stress = state.stresses(panel)
    axes[0].plot(s, kappa[:, 1], label="κ₂ weak axis (out of the panel's plane)")
    axes[0].plot(s, kappa[:, 0], label="κ₁ strong axis (in the panel's plane)")
    axes[0].plot(s, state.twist_rate, ls="--", label="twist rate τ (rad/m)")
    axes[0].set_ylabel("curvature (1/m)")
    axes[1].plot(s, b22 * kappa[:, 1] / 1e3, label="M₂ = E w t³/12 · κ₂")
    axes[1].plot(s, b11 * kappa[:, 0] / 1e3, label="M₁ = E t w³/12 · κ₁")
    axes[1].set_ylabel("bending moment (kN·m)")
    sigma = stress["weak_axis_bending"] + stress["strong_axis_bending"]
    axes[2].plot(s, stress["weak_axis_bending"] / 1e6, label="σ weak axis")
    axes[2].plot(s, stress["strong_axis_bending"] / 1e6, label="σ strong axis")
    axes[2].plot(s, sigma / 1e6, color="k", label="σ weak + σ strong (corner)")
    axes[2].axhline(m.f_m / 1e6, color="firebrick", lw=1.5, label=f"f_m = {m.f_m / 1e6:g} MPa")
    axes[2].set_ylabel("σ (MPa)")
    axes[3].plot(s, stress["torsional_shear"] / 1e6, color="k", label="τ torsional shear")
    axes[3].axhline(m.f_v / 1e6, color="firebrick", lw=1.5, label=f"f_v = {m.f_v / 1e6:g} MPa")
    axes[3].set_ylabel("τ (MPa)")
    axes[3].set_xlabel(f"arc length s from the start support (m), 0 … {panel.length:g}")
    if marks:
        # The connectors as dotted lines across each axes: one collection per axes, drawn
        # as axvline draws them (butt caps, dashes scaled by the width), and left out of
        # the data limits as axvline leaves them out of y's.
        xs = np.array([c.s for c in marks])
        segments = np.stack([np.stack([xs, np.zeros_like(xs)], 1), np.stack([xs, np.ones_like(xs)], 1)], 1)
        for a in axes:
            lines = LineCollection(
                cast(Any, segments), colors="0.6", linewidths=0.8, linestyles=":", capstyle="butt",
                transform=a.get_xaxis_transform(), zorder=2,
            )
            a.add_collection(lines, autolim=False)
    for c in marks:
        axes[0].annotate(
            plot_text(f"{c.role} {c.partner}"),
            (c.s, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            rotation=90,
            va="top",
            ha="right",
            color="0.4",
        )
    for a in axes:
        a.grid(True, color="0.92", lw=0.6)
        _legend_layer(a, *a.get_legend_handles_labels(), fontsize=7, loc="upper right")
        a.set_xlim(0.0, panel.length)
    ub, ut = sigma.max(initial=0.0) / m.f_m, stress["torsional_shear"].max(initial=0.0) / m.f_v
    fig.suptitle(
        f"{_title(result)} — panel {plot_text(panel.name)}, stage {result.final.name}: "
        f"utilisation bending {ub:.2f}, torsion {ut:.2f}",
        fontsize=11,
    )


class _Layer(Artist):
    """Pixels drawn once and composited where they were drawn: ``rgba`` (h, w, 4) uint8,
    not premultiplied, its top row first, its lower left corner at (x0, y0) in display
    pixels. It draws through a gc of its own: no clip, no alpha of its own."""

    def __init__(self, rgba: np.ndarray, x0: int, y0: int, zorder: float) -> None:
        super().__init__()
        self.rgba, self.x0, self.y0 = rgba, x0, y0
        self.set_zorder(zorder)

    def draw(self, renderer: Any) -> None:
        if not self.get_visible():
            return
        gc = renderer.new_gc()
        renderer.draw_image(gc, self.x0, self.y0, self.rgba[::-1])  # Agg's images: bottom row first
        gc.restore()

    def get_window_extent(self, renderer: Any = None) -> Bbox:
        h, w = self.rgba.shape[:2]
        return Bbox.from_bounds(self.x0, self.y0, w, h)


# Each legend drawn, by what decides its pixels (see _legend_layer); per process.
_LEGENDS: dict[tuple[Any, ...], tuple[np.ndarray, int, int]] = {}
_LEGENDS_KEPT = 64  # at most this many kept: a sweep draws many designs in one process


def _legend_layer(ax: Axes, handles: list[Any], labels: list[str], **kwargs: Any) -> None:
    """``ax.legend(handles, labels, **kwargs)``, drawn once per process and then put down
    as its pixels (:class:`_Layer`) wherever the same legend comes at the same place: a
    legend was ~30 % of a panel figure's drawing, and the panel figures' four legends
    read the same on every panel. Its pixels are those of the legend drawn alone on a
    transparent layer, composited over the axes (a legend's frame is translucent): within
    one level of 255 of drawing it in place, and the same whether the layer was just
    drawn or kept (so which process draws which figure changes nothing). Handles other
    than plain lines are drawn as a legend, as before."""
    fig = cast(Figure, ax.figure)
    if not all(type(h) is Line2D for h in handles):
        ax.legend(handles, labels, **kwargs)
        return
    styles = tuple(
        (to_rgba(h.get_color(), h.get_alpha()), h.get_linestyle(), h.get_linewidth(), h.get_marker(), h.get_markersize())
        for h in handles
    )
    ax.apply_aspect()  # where the axes will be drawn (a 3D axes shrinks to its box)
    place = (tuple(ax.get_position().bounds), tuple(fig.get_size_inches()), fig.dpi)
    key = (tuple(labels), styles, tuple(sorted(kwargs.items())), place)
    if key not in _LEGENDS:
        legend = ax.legend(handles, labels, **kwargs)
        _LEGENDS[key] = _drawn_alone(legend, fig)
        legend.remove()
        while len(_LEGENDS) > _LEGENDS_KEPT:
            del _LEGENDS[next(iter(_LEGENDS))]
    rgba, x0, y0 = _LEGENDS[key]
    ax.add_artist(_Layer(rgba, x0, y0, zorder=Legend.zorder))


_LAYER: dict[str, Any] = {}


def _drawn_alone(artist: Any, fig: Figure) -> tuple[np.ndarray, int, int]:
    """An artist drawn alone on a transparent layer the size of ``fig``: the pixels of
    its box (and a 2 px margin for antialiasing) and their lower left corner."""
    width, height = (int(round(v)) for v in fig.bbox.size)
    # One layer kept, cleared for each legend: the texts drawn on a layer keep it (a Text
    # holds its last renderer), so one made per legend stayed until the cycle collector
    # ran (+23 MB at the gridshell's peak).
    if _LAYER.get("size") != (width, height, fig.dpi):
        _LAYER.update(size=(width, height, fig.dpi), renderer=cast(Any, RendererAgg)(width, height, fig.dpi))
    layer = _LAYER["renderer"]
    layer.clear()
    artist.draw(layer)
    box = artist.get_window_extent(layer)
    x0, y0 = max(int(np.floor(box.x0)) - 2, 0), max(int(np.floor(box.y0)) - 2, 0)
    x1, y1 = min(int(np.ceil(box.x1)) + 2, width), min(int(np.ceil(box.y1)) + 2, height)
    rgba = np.asarray(layer.buffer_rgba())[height - y1 : height - y0, x0:x1].copy()
    return rgba, x0, y0


class PngWriter:
    """Draws on the calling thread and hands the pixels to one worker thread that encodes
    and writes the PNG (:func:`png_bytes`; zlib and numpy's copies release the GIL, so
    the next figure, or the next group of files, is built meanwhile). :meth:`close`
    waits for every queued file and raises the first failed write's error."""

    def __init__(self) -> None:
        from concurrent.futures import Future, ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(1, thread_name_prefix="interlace-png")
        self._jobs: list[Future[None]] = []

    def write(self, canvas: Any, path: Path, crop: tuple[int, int, int, int] | None = None) -> None:
        """Queues the PNG of what ``canvas`` (a FigureCanvasAgg) shows now; ``crop``:
        (x0, y0, x1, y1) in pixels from the top left, if only that part is wanted."""
        rgba = np.asarray(canvas.buffer_rgba())
        if crop is not None:
            x0, y0, x1, y1 = crop
            rgba = rgba[y0:y1, x0:x1]
        rows, opaque = _png_rows(rgba)  # a copy: the canvas draws the next figure meanwhile
        self._jobs.append(self._pool.submit(_write_png, path, rows, opaque, rgba.shape[1], float(canvas.figure.dpi)))

    def save(self, fig: Figure, path: Path) -> None:
        canvas: Any = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
        canvas.draw()
        self.write(canvas, path)

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        jobs, self._jobs = self._jobs, []
        for job in jobs:
            job.result()  # raises a failed write's error

    def __enter__(self) -> PngWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.close()
        else:  # already failing: wait for the thread, keep the first error
            self._pool.shutdown(wait=True)


@contextlib.contextmanager
def _writer(png: PngWriter | None) -> Iterator[PngWriter]:
    """``png`` if given (its owner closes it), else a writer of its own, closed here."""
    if png is not None:
        yield png
        return
    with PngWriter() as own:
        yield own


PNG_LEVEL = 3  # zlib level: unfiltered, level 3 is smaller than Pillow's level 6 on these figures


def png_bytes(rgba: np.ndarray, dpi: float) -> bytes:
    """An (h, w, 4) uint8 image as a PNG: RGB when every pixel is opaque (the figures'
    white background), else RGBA; the resolution (pHYs) and software (tEXt) chunks as
    matplotlib writes them.

    Written here rather than by Pillow: Pillow chooses a filter per row by trying all
    five, ~2/3 of its encoding time, where a figure's flat colours compress better
    unfiltered (the stage render: 197 kB in 11 ms against Pillow's 231 kB in 55 ms)."""
    rows, opaque = _png_rows(rgba)
    return _png_file(rows, opaque, rgba.shape[1], dpi)


def _png_rows(rgba: np.ndarray) -> tuple[np.ndarray, bool]:
    """The PNG's rows of an (h, w, 4) uint8 image: each a filter type byte (0: none),
    then its pixels, RGB if every pixel is opaque (the second value), else RGBA. Copied
    one channel at a time: as fast as a plain copy, where one (h, w, 3) slice assigned
    at once was ~9 ms a figure (numpy's inner loop over three bytes a pixel)."""
    h, w = rgba.shape[:2]
    # Every alpha 255: each pixel read as one little-endian word, alpha its top byte (~5×
    # faster than comparing the alpha channel's strided bytes).
    opaque = bool((np.ascontiguousarray(rgba).view("<u4") >= 0xFF000000).all())
    channels = 3 if opaque else 4
    rows = np.empty((h, 1 + w * channels), np.uint8)
    rows[:, 0] = 0
    for c in range(channels):
        rows[:, 1 + c :: channels] = rgba[..., c]
    return rows, opaque


def _png_file(rows: np.ndarray, opaque: bool, w: int, dpi: float) -> bytes:
    """The PNG file of :func:`_png_rows`' rows, ``w`` pixels wide."""
    import zlib

    import matplotlib

    h = len(rows)
    ppm = int(dpi / 0.0254 + 0.5)  # pixels per metre, rounded as Pillow does

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return len(data).to_bytes(4, "big") + body + zlib.crc32(body).to_bytes(4, "big")

    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/".encode("latin-1")
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            chunk(b"IHDR", w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([8, 2 if opaque else 6, 0, 0, 0])),
            chunk(b"tEXt", b"Software\x00" + software),
            chunk(b"pHYs", ppm.to_bytes(4, "big") * 2 + b"\x01"),
            chunk(b"IDAT", zlib.compress(rows.data, PNG_LEVEL)),
            chunk(b"IEND", b""),
        ]
    )


def _write_png(path: Path, rows: np.ndarray, opaque: bool, w: int, dpi: float) -> None:
    Path(path).write_bytes(_png_file(rows, opaque, w, dpi))


def _scenes(result: Result) -> tuple[dict[str, Scene], Scene, str, np.ndarray]:
    """Each rod stage's scene, the final one, its caption and the limits all renders share."""
    scenes = {s: _rod_scene(result, s) for s in result.stages}
    final, caption = final_scene(result)
    return scenes, final, caption, _limits([*scenes.values(), final])


def write_diagram(result: Result, directory: Path, png: PngWriter | None = None) -> None:
    """diagram.png, cropped as ``bbox_inches="tight"`` crops it (the legend outside the
    axes kept)."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    fig = diagram(result)
    canvas: Any = fig.canvas
    # The crop box from the text extents tight_layout has just measured, padded as
    # savefig pads it (0.1 in). Where it lies inside the figure (as on every case
    # study) the figure is drawn once and that part of its pixels written; "tight"
    # would lay the figure out once more and draw it shifted by a fraction of a pixel.
    crop = fig.get_tightbbox(canvas.get_renderer()).padded(0.1)
    dpi, (width, height) = fig.dpi, fig.get_size_inches()
    # The size savefig gives the cropped figure (its canvas truncates to whole pixels),
    # from the box's lower left corner.
    x0, bottom = round(crop.x0 * dpi), round((height - crop.y0) * dpi)
    x1, top = x0 + int(crop.width * dpi), bottom - int(crop.height * dpi)
    path = Path(directory) / "diagram.png"
    if x0 < 0 or top < 0 or x1 > round(width * dpi) or bottom > round(height * dpi):
        fig.savefig(path, bbox_inches=crop)  # a long legend past the figure's edge
        return
    with _writer(png) as writer:
        canvas.draw()
        writer.write(canvas, path, (x0, top, x1, bottom))


def write_renders(result: Result, directory: Path, png: PngWriter | None = None) -> _Renders:
    """stage_<S>.png for each rod stage run and final.png. Returns their figure, for
    :func:`write_utilisation` to draw on."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    scenes, final, caption, limits = _scenes(result)
    with _writer(png) as writer:
        renders = _Renders(limits)
        for s, scene in scenes.items():
            renders.write(writer, directory / f"stage_{s}.png", result, scene, s, f"stage {s}: {STAGE_TITLES.get(s, s)}")
        renders.write(writer, directory / "final.png", result, final, "final", f"final geometry ({caption})")
    return renders


def write_utilisation(
    result: Result,
    directory: Path,
    final_meshes: list[PanelMesh] | None = None,
    png: PngWriter | None = None,
    renders: _Renders | None = None,
) -> None:
    """utilisation.png; ``final_meshes``: ``panel_meshes(result, "final")``, if already
    built; ``renders``: what :func:`write_renders` returned for this result, if it ran
    here (see :func:`utilisation_figure`)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    _, final, caption, limits = _scenes(result)
    with _writer(png) as writer:
        fig = utilisation_figure(result, final, limits, caption, final_meshes, renders)
        writer.save(fig, directory / "utilisation.png")


def write_panel_figures(
    result: Result,
    directory: Path,
    png: PngWriter | None = None,
    panels: list[int] | None = None,
    sheet: _PanelSheet | None = None,
) -> None:
    """panel_<name>.png for each panel, or for the panels of the indices ``panels``;
    ``sheet``: the figure to draw on, if one is kept from call to call."""
    if not result.stages:
        return
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stems = sheet_names(result)
    sheet = sheet if sheet is not None else _PanelSheet()
    with _writer(png) as writer:
        for k in range(len(result.design.panels)) if panels is None else panels:
            writer.write(sheet.draw(result, k), directory / f"panel_{stems[result.design.panels[k].name]}.png")


def write_figures(result: Result, directory: Path, final_meshes: list[PanelMesh] | None = None) -> None:
    """Writes diagram.png, stage_<S>.png for each rod stage run, final.png, utilisation.png
    and panel_<name>.png per panel. ``final_meshes``: ``panel_meshes(result, "final")``,
    if already built. (``interlace.output`` runs the same writers one by one, timed.)"""
    with PngWriter() as png:
        write_diagram(result, directory, png)
        renders = write_renders(result, directory, png)
        write_utilisation(result, directory, final_meshes, png, renders)
        write_panel_figures(result, directory, png)
