"""The figures' triangle meshes (``plots._Faces``: one renderer call, flat colours, far
to near): a near face covers a far one whatever order the faces come in, in 3D and in
the 2D projections; faces tile without seams; and a render comes out where the
Poly3DCollection it replaced drew it (same camera, limits and depth order)."""

from __future__ import annotations

import numpy as np
from export_case import shelled
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from interlace import plots

RED, BLUE = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


def _rgb(fig) -> np.ndarray:
    """The figure's pixels (h, w, 3) as drawn by Agg, top row first."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)


def _square(x0: float, y0: float, size: float, z: float, n: int = 1) -> np.ndarray:
    """A square in the plane z = const as 2 n² triangles (F, 3, 3)."""
    s = np.linspace(0.0, size, n + 1)
    tris = []
    for i in range(n):
        for j in range(n):
            a, b = (x0 + s[i], y0 + s[j]), (x0 + s[i + 1], y0 + s[j])
            c, d = (x0 + s[i + 1], y0 + s[j + 1]), (x0 + s[i], y0 + s[j + 1])
            tris += [[a, b, c], [a, c, d]]
    xy = np.array(tris)
    return np.concatenate([xy, np.full((*xy.shape[:2], 1), z)], axis=2)


def _pixel_of(fig, ax, point: np.ndarray) -> tuple[int, int]:
    """The (row, column) of a 3D data point on the figure."""
    from mpl_toolkits.mplot3d.proj3d import proj_transform

    fig.canvas.draw()
    x, y, _ = proj_transform(*point, ax.get_proj())
    px, py = ax.transData.transform((float(x), float(y)))
    return int(fig.bbox.height - py), int(px)


def _scene3d(elev: float) -> tuple[object, object, np.ndarray]:
    """Two overlapping squares, the upper (z = 1, red) listed first, seen from ``elev``."""
    fig = plots._figure((4.0, 4.0))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.set_xlim(0, 3)
    ax.set_ylim(0, 3)
    ax.set_zlim(0, 1)
    ax.view_init(elev=elev, azim=-60.0)
    ax.set_axis_off()
    upper, lower = _square(0.5, 0.5, 2.0, 1.0), _square(0.5, 0.5, 2.0, 0.0)
    rgb = np.concatenate([np.tile(RED, (len(upper), 1)), np.tile(BLUE, (len(lower), 1))])
    ax.add_artist(plots._Faces(np.concatenate([upper, lower]), rgb, zorder=2))
    return fig, ax, _rgb(fig)


def test_a_near_face_covers_a_far_one_in_3d_whatever_their_order():
    # From above the upper (red) square is in front; from below the lower (blue) one.
    for elev, near in ((60.0, RED), (-60.0, BLUE)):
        fig, ax, rgb = _scene3d(elev)
        # The squares' common centre column, seen from either side: inside both.
        row, col = _pixel_of(fig, ax, np.array([1.5, 1.5, 0.5]))
        assert np.array_equal(rgb[row, col], (near * 255).astype(int)), elev


def test_a_near_face_covers_a_far_one_in_a_projection():
    # Plan view (x, y), depth z: low faces first, so the high (red) one is on top,
    # though it is listed first; drawn the other way round, blue would show.
    for depth_sign, top in ((1.0, RED), (-1.0, BLUE)):
        fig = plots._figure((3.0, 3.0))
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_xlim(0, 3)
        ax.set_ylim(0, 3)
        ax.set_axis_off()
        high, low = _square(0.5, 0.5, 2.0, 1.0), _square(1.0, 1.0, 2.0, 0.0)
        tris = np.concatenate([high, low])
        rgb = np.concatenate([np.tile(RED, (len(high), 1)), np.tile(BLUE, (len(low), 1))])
        ax.add_artist(plots._Faces(tris, rgb, zorder=1, plane=(0, 1), depth=depth_sign * tris[:, :, 2].mean(axis=1)))
        px = _rgb(fig)
        x, y = ax.transData.transform((2.0, 2.0))  # inside both squares
        assert np.array_equal(px[int(fig.bbox.height - y), int(x)], (top * 255).astype(int))


def test_faces_tile_without_seams():
    # A square of 2·30² small triangles in one colour: every pixel inside it has that
    # colour exactly, none shows the white behind (antialiased edges between the
    # triangles would, where nothing closes them).
    fig = plots._figure((3.0, 3.0))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_axis_off()
    colour = np.array([51, 128, 179]) / 255
    tris = _square(0.1, 0.1, 0.8, 0.0, n=30)
    ax.add_artist(plots._Faces(tris, np.tile(colour, (len(tris), 1)), zorder=1, plane=(0, 1), depth=np.zeros(len(tris))))
    px = _rgb(fig)
    (x0, y0), (x1, y1) = ax.transData.transform([(0.1, 0.1), (0.9, 0.9)])
    h = fig.bbox.height
    inside = px[int(h - y1) + 2 : int(h - y0) - 2, int(x0) + 2 : int(x1) - 2]
    assert inside.size and np.all(inside == (51, 128, 179))
    # The check can fail: the same square without its inner faces' overlap (a
    # PolyCollection without edges) shows seams.
    from matplotlib.collections import PolyCollection

    fig2 = plots._figure((3.0, 3.0))
    ax2 = fig2.add_axes((0.0, 0.0, 1.0, 1.0))
    ax2.set_xlim(0, 1)
    ax2.set_ylim(0, 1)
    ax2.set_axis_off()
    ax2.add_collection(PolyCollection(list(tris[:, :, :2]), facecolors=colour, edgecolors="none"))
    seams = _rgb(fig2)[int(h - y1) + 2 : int(h - y0) - 2, int(x0) + 2 : int(x1) - 2]
    assert not np.all(seams == (51, 128, 179))


def test_render_matches_the_poly3dcollection_it_replaced():
    # The final render's faces drawn as before (a Poly3DCollection with edges in the face
    # colour) and now: the same pixels but along the meshes' outlines, where Agg's
    # half-pixel widening of each triangle differs from the 0.3 pt edge.
    result = shelled()
    scene, _ = plots.final_scene(result)
    limits = plots._limits([scene])
    colours = plots._panel_colours(len(scene))

    def drawn(old: bool) -> np.ndarray:
        fig = plots._figure(plots.RENDER_SIZE)
        ax = plots._axes(fig, limits)
        tris = np.concatenate([p[f] for _, p, f, _ in scene])
        rgb = np.concatenate([plots._shaded(c, p, f, 0.35) for (_, p, f, _), c in zip(scene, colours, strict=True)])
        if old:
            ax.add_collection3d(Poly3DCollection(tris, facecolors=rgb, edgecolors=rgb, linewidths=0.3, zorder=2))
        else:
            ax.add_artist(plots._Faces(tris, rgb, zorder=2))
        return _rgb(fig)

    old, new = drawn(True), drawn(False)
    diff = np.abs(old - new).max(axis=2)
    background = np.all(old == old[5, 5], axis=2) & np.all(new == new[5, 5], axis=2)
    drawn_px = (~background).sum()
    assert drawn_px > 10_000
    assert (diff > 8).sum() < 0.15 * drawn_px  # outlines only (measured ~4 %)
    assert (diff > 96).sum() < 0.002 * drawn_px  # no face in the wrong place or order
    # The check can fail: another camera puts the faces elsewhere.
    fig = plots._figure(plots.RENDER_SIZE)
    ax = plots._axes(fig, limits)
    ax.view_init(elev=plots.ELEV + 8, azim=plots.AZIM)
    tris = np.concatenate([p[f] for _, p, f, _ in scene])
    ax.add_artist(plots._Faces(tris, np.tile(RED, (len(tris), 1)), zorder=2))
    assert (np.abs(old - _rgb(fig)).max(axis=2) > 96).sum() > 0.002 * drawn_px
