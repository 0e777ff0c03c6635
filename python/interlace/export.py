"""Geometry exports: centrelines and panel surfaces per stage (PLY, GLB, OBJ, JSON)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .result import Result


def panel_surface(vertices: np.ndarray, m1: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """A two-row strip mesh of a panel's mid-surface from its centreline and width direction."""
    n = len(vertices) - 1
    # m1 lives on edges; average to vertices (ends take their edge's).
    mv = np.empty_like(vertices)
    mv[0], mv[-1] = m1[0], m1[-1]
    mv[1:-1] = m1[:-1] + m1[1:]
    mv /= np.linalg.norm(mv, axis=1, keepdims=True)
    pts = np.concatenate([vertices - 0.5 * width * mv, vertices + 0.5 * width * mv])
    faces = []
    for i in range(n):
        a, b, c, d = i, i + 1, n + 1 + i, n + 2 + i
        faces += [(a, b, d), (a, d, c)]
    return pts, np.asarray(faces, dtype=np.int64)


def stage_meshes(result: Result, stage: str):
    """(name, vertices, faces) per panel for a rod stage."""
    st = result.stages[stage]
    out = []
    for panel, state in zip(result.design.panels, st.panels, strict=True):
        v, f = panel_surface(state.vertices, state.m1, panel.width)
        out.append((panel.name, v, f))
    return out


def write_meshes(result: Result, directory: Path) -> None:
    import trimesh

    directory.mkdir(parents=True, exist_ok=True)
    for stage in result.stages:
        meshes = stage_meshes(result, stage)
        scene = trimesh.Scene()
        for name, v, f in meshes:
            scene.add_geometry(trimesh.Trimesh(v, f, process=False), node_name=name, geom_name=name)
        scene.export(directory / f"{stage}.glb")
        trimesh.util.concatenate([trimesh.Trimesh(v, f, process=False) for _, v, f in meshes]).export(
            directory / f"{stage}.ply"
        )
        lines = {p.name: p.vertices.tolist() for p in result.stages[stage].panels}
        (directory / f"{stage}_centrelines.json").write_text(json.dumps(lines))
