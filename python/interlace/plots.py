"""Figures of a run (PNG): the interlaced diagram, one render per stage, utilisation.

Drawn with matplotlib's object API (``Figure`` + Agg), never pyplot, so no display or
global state is touched. All 3D renders share one camera and one set of axis limits,
so the stage pictures can be flipped through like the paper's figures (b)–(e).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial import cKDTree

from .export import shell_meshes, stage_meshes
from .names import plot_text
from .report import STAGE_TITLES, bending_utilisation
from .result import Result

DPI = 150
RENDER_SIZE = (9.0, 6.5)  # in; every 3D render has the same pixel size
ELEV, AZIM = 24.0, -58.0  # the one camera (degrees)
LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
UTILISATION_CMAP = "plasma"

Scene = list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]  # (name, points, faces, centreline)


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
    fig = Figure(figsize=(8.0, 7.0), dpi=DPI)
    ax = fig.add_subplot()
    ends = np.array([[p.start[:2], p.end[:2]] for p in design.panels])
    extent = float(np.ptp(ends.reshape(-1, 2), axis=0).max()) or 1.0
    for k in range(len(design.panels)):
        a, b = ends[k]
        ax.plot(*zip(a, b, strict=True), color=colours[k], lw=2.5, solid_capstyle="round", zorder=2)
        ax.plot(*ends[k].T, "k^", ms=7, zorder=6)
        d = (b - a) / np.linalg.norm(b - a)
        for point, sign in ((a, -1.0), (b, 1.0)):
            ax.text(
                *(point + sign * 0.045 * extent * d),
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
            xy=h,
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
    ax.set_title(f"{_title(result)} — interlaced diagram (plan view)")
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
    return np.clip(np.broadcast_to(rgb, (len(faces), 3)) * (ambient + (1 - ambient) * lam)[:, None], 0, 1)


def _axes(fig: Figure, limits: np.ndarray):
    ax = fig.add_axes((-0.02, 0.0, 0.88, 0.9), projection="3d", computed_zorder=False)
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


def _draw(ax, scene: Scene, face_rgb: list[np.ndarray], ambient: float) -> None:
    z0 = ax.get_zlim()[0]
    for _, _, _, line in scene:  # shadows: the plan of each centreline on the ground
        ax.plot(line[:, 0], line[:, 1], np.full(len(line), z0), color="0.78", lw=1.2, zorder=1)
    tris = np.concatenate([pts[faces] for _, pts, faces, _ in scene])
    colours = np.concatenate(
        [_shaded(rgb, pts, faces, ambient) for (_, pts, faces, _), rgb in zip(scene, face_rgb, strict=True)]
    )
    # One collection for all panels, so faces are depth-sorted across panels.
    ax.add_collection3d(
        Poly3DCollection(tris, facecolors=colours, edgecolors=colours, linewidths=0.3, zorder=2)
    )
    supports = np.array([line[[0, -1]] for _, _, _, line in scene]).reshape(-1, 3)
    ax.scatter(*supports.T, marker="^", s=40, color="k", depthshade=False, zorder=4)


def _connectors(ax, result: Result, scene: Scene, stage: str) -> None:
    """Stage II: the vertices Stage III couples (the paper's highlighted vertices);
    later: the connectors as segments between the coupled vertices."""
    if "III" not in result.stages:
        return
    st = result.stages["III"]
    design = result.design

    def at(name: str, vertex: int) -> np.ndarray:
        # The scene's centreline point nearest the coupled rod vertex: the vertex itself
        # for rod stages, its place on the shell's (finer) middle row after the shell stage.
        k = design.panel_index(name)
        line = scene[k][3]
        return line[np.argmin(np.linalg.norm(line - st.panels[k].vertices[vertex], axis=1))]

    for o in st.overlaps:
        a, b = at(o["over"], o["over_vertex"]), at(o["under"], o["under_vertex"])
        if stage == "II":
            ax.scatter(*np.stack([a, b]).T, s=22, color="crimson", depthshade=False, zorder=5)
        else:
            ax.plot(*np.stack([a, b]).T, color="k", lw=2.0, zorder=5)


def _legend(ax, result: Result, colours: np.ndarray) -> None:
    names = [plot_text(p.name) for p in result.design.panels]
    if len(names) > 20:
        return
    handles = [Line2D([], [], color=c, lw=6) for c in colours]
    ax.legend(handles, names, loc="upper left", fontsize=8, ncol=1 + len(names) // 8, frameon=False)


def render(result: Result, scene: Scene, limits: np.ndarray, stage: str, caption: str) -> Figure:
    fig = Figure(figsize=RENDER_SIZE, dpi=DPI)
    ax = _axes(fig, limits)
    colours = _panel_colours(len(scene))
    _draw(ax, scene, list(colours), ambient=0.35)
    if stage != "I":
        _connectors(ax, result, scene, stage)
    _legend(ax, result, colours)
    top = max(float(line[:, 2].max()) for *_, line in scene)
    fig.suptitle(f"{_title(result)} — {caption}", fontsize=13, x=0.45, y=0.96)
    fig.text(0.45, 0.905, f"highest centreline point z = {top:.3f} m", ha="center", fontsize=9, color="0.3")
    return fig


def utilisation_figure(result: Result, scene: Scene, limits: np.ndarray, caption: str) -> Figure:
    """The final geometry coloured by the last rod stage's bending utilisation."""
    per_vertex = []
    for panel, state in zip(result.design.panels, result.final.panels, strict=True):
        u = bending_utilisation(state, panel)
        per_vertex.append(np.concatenate([u[:1], u, u[-1:]]))  # end vertices take their neighbour's
    top = max(float(u.max()) for u in per_vertex)
    norm = Normalize(0.0, max(1.0, top))
    cmap = colormaps[UTILISATION_CMAP]
    face_rgb = []
    for (_, pts, faces, _), state, u in zip(scene, result.final.panels, per_vertex, strict=True):
        # A face takes the utilisation of the rod vertex nearest its centroid: this holds
        # for the rod stages' strips and the shell stage's meshes alike.
        near = cKDTree(state.vertices).query(pts[faces].mean(axis=1))[1]
        face_rgb.append(cmap(norm(u[near]))[:, :3])
    fig = Figure(figsize=RENDER_SIZE, dpi=DPI)
    ax = _axes(fig, limits)
    _draw(ax, scene, face_rgb, ambient=0.6)
    cax = fig.add_axes((0.885, 0.16, 0.022, 0.6))
    bar = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
    bar.set_label(r"bending utilisation $(\sigma_\mathrm{weak} + \sigma_\mathrm{strong})\,/\,f_m$ (–)")
    if norm.vmax > 1.0:
        bar.ax.axhline(1.0, color="k", lw=1.5)
    k = int(np.argmax([u.max() for u in per_vertex]))
    fig.suptitle(
        f"{_title(result)} — bending utilisation, final geometry ({caption})", fontsize=13, x=0.45, y=0.96
    )
    fig.text(
        0.45,
        0.905,
        f"stresses of stage {result.final.name}; max {top:.3f} in {plot_text(result.design.panels[k].name)}",
        ha="center",
        fontsize=9,
        color="0.3",
    )
    return fig


def write_figures(result: Result, directory: Path) -> None:
    """Writes diagram.png, stage_<S>.png for each rod stage run, final.png, utilisation.png."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    diagram(result).savefig(directory / "diagram.png", bbox_inches="tight")  # keeps the legend
    scenes = {s: _rod_scene(result, s) for s in result.stages}
    final, caption = final_scene(result)
    limits = _limits([*scenes.values(), final])
    for s, scene in scenes.items():
        fig = render(result, scene, limits, s, f"stage {s}: {STAGE_TITLES.get(s, s)}")
        fig.savefig(directory / f"stage_{s}.png")
    render(result, final, limits, "final", f"final geometry ({caption})").savefig(directory / "final.png")
    utilisation_figure(result, final, limits, caption).savefig(directory / "utilisation.png")
