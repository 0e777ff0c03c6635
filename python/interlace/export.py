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


def shell_meshes(result: Result):
    """(name, vertices, faces) per panel of the shell stage's mesh, or None if it did not run."""
    mesh = (result.shell or {}).get("mesh")
    if not mesh:
        return None
    v = np.asarray(mesh["vertices"], dtype=float)
    f = np.asarray(mesh["triangles"], dtype=np.int64)
    tp = np.asarray(mesh["triangle_panels"], dtype=np.int64)
    out = []
    for k, panel in enumerate(result.design.panels):
        faces = f[tp == k]
        used = np.unique(faces)
        remap = np.full(len(v), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        out.append((panel.name, v[used], remap[faces]))
    return out


def final_meshes(result: Result):
    """The final geometry: the shell stage's meshes when it ran, else the last rod stage's."""
    return shell_meshes(result) or stage_meshes(result, result.final.name)


def _write(directory: Path, name: str, meshes) -> None:
    import trimesh

    scene = trimesh.Scene()
    for panel, v, f in meshes:
        scene.add_geometry(trimesh.Trimesh(v, f, process=False), node_name=panel, geom_name=panel)
    scene.export(directory / f"{name}.glb")
    trimesh.util.concatenate([trimesh.Trimesh(v, f, process=False) for _, v, f in meshes]).export(
        directory / f"{name}.ply"
    )


def write_meshes(result: Result, directory: Path) -> None:
    """<stage>.glb/.ply per rod stage (and shell), final.glb/.ply, centrelines as JSON;
    one named node per panel in each glb."""
    directory.mkdir(parents=True, exist_ok=True)
    for stage in result.stages:
        _write(directory, stage, stage_meshes(result, stage))
        lines = {p.name: p.vertices.tolist() for p in result.stages[stage].panels}
        (directory / f"{stage}_centrelines.json").write_text(json.dumps(lines))
    shell = shell_meshes(result)
    if shell:
        _write(directory, "shell", shell)
        lines = {p["name"]: p["vertices"] for p in result.shell["panels"]}
        (directory / "shell_centrelines.json").write_text(json.dumps(lines))
    _write(directory, "final", final_meshes(result))
