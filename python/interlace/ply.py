"""PLY export (binary little-endian): all panels of a view in one file, z-up as in
``result.json``, with per-vertex normals and utilisation colours and a ``panel`` index
per face (the position of the panel in the design), so a tool can split it again.

Written with numpy (a header and two packed record arrays): the layout is the one
trimesh wrote before (float32 x y z nx ny nz, uchar red green blue alpha; faces as
uchar count + int32 indices, then int32 panel), without importing trimesh for it
(0.1–0.4 s per process). Far from the origin (:func:`interlace.export.site_origin` is
not zero: site coordinates) x y z are doubles, since floats at a UTM northing of
5·10⁶ m lose the panel's width.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .export import PanelMesh, site_origin, utilisation_rgb


def _vertex(position: str) -> np.dtype:
    return np.dtype(
        [("x", position), ("y", position), ("z", position), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        + [("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
    )
_FACE = np.dtype([("count", "u1"), ("vertex_indices", "<i4", (3,)), ("panel", "<i4")])


def ply_bytes(meshes: list[PanelMesh]) -> bytes:
    """One view's panels as a binary PLY."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    vertices = np.concatenate([m.vertices for m in meshes])
    normals = np.concatenate([m.normals for m in meshes])
    colours = np.concatenate([utilisation_rgb(m.utilisation) for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
    double = bool(site_origin([vertices]).any()) if len(vertices) else False
    v = np.empty(len(vertices), dtype=_vertex("<f8" if double else "<f4"))
    for i, axis in enumerate("xyz"):
        v[axis] = vertices[:, i]
        v["n" + axis] = normals[:, i]
    rgb = np.round(colours * 255).astype(np.uint8)
    v["red"], v["green"], v["blue"], v["alpha"] = rgb[:, 0], rgb[:, 1], rgb[:, 2], 255
    f = np.empty(len(faces), dtype=_FACE)
    f["count"] = 3
    f["vertex_indices"] = faces
    f["panel"] = np.concatenate([np.full(len(m.faces), k, dtype=np.int32) for k, m in enumerate(meshes)])
    header = "\n".join(
        [
            "ply",
            "format binary_little_endian 1.0",
            "comment written by interlace",
            f"element vertex {len(v)}",
            *(f"property {'double' if double else 'float'} {name}" for name in ("x", "y", "z")),
            *(f"property float {name}" for name in ("nx", "ny", "nz")),
            *(f"property uchar {name}" for name in ("red", "green", "blue", "alpha")),
            f"element face {len(f)}",
            "property list uchar int vertex_indices",
            "property int panel",
            "end_header",
            "",
        ]
    )
    return header.encode("ascii") + v.tobytes() + f.tobytes()


def write_ply(meshes: list[PanelMesh], path: Path) -> None:
    Path(path).write_bytes(ply_bytes(meshes))
