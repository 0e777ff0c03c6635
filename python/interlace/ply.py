"""PLY export (binary, via trimesh): all panels of a view in one file, z-up as in
``result.json``, with per-vertex normals and utilisation colours and a ``panel`` index
per face (the position of the panel in the design), so a tool can split it again."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .export import PanelMesh, utilisation_rgb


def write_ply(meshes: list[PanelMesh], path: Path) -> None:
    import trimesh

    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    vertices = np.concatenate([m.vertices for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
    colours = np.concatenate([utilisation_rgb(m.utilisation) for m in meshes])
    rgba = np.concatenate([np.round(colours * 255), np.full((len(colours), 1), 255)], axis=1).astype(np.uint8)
    mesh = trimesh.Trimesh(
        vertices,
        faces,
        vertex_normals=np.concatenate([m.normals for m in meshes]),
        vertex_colors=rgba,
        process=False,
    )
    mesh.face_attributes["panel"] = np.concatenate(
        [np.full(len(m.faces), k, dtype=np.int32) for k, m in enumerate(meshes)]
    )
    mesh.export(path, file_type="ply", include_attributes=True)
