"""GLB (binary glTF 2.0) export, written with pygltflib.

interlace works z-up; glTF is y-up by its specification. The vertex data stay in
interlace's coordinates (metres, z-up, so numbers match ``result.json``) and the
scene's one root node, named after the design, carries the rotation of −90° about x
that turns z-up into y-up: (x, y, z) ↦ (x, z, −y). Every viewer that follows the
spec then shows the structure standing on its supports. Far from the origin (site
coordinates: :func:`interlace.export.site_origin` is not zero) the vertices are held
relative to that origin, whole kilometres, and each panel node is translated by it
(a node's translation is a JSON number, double precision), since single-precision
vertices at a UTM northing of 5·10⁶ m lose the panel's width.

Under the root, one node per panel, named as the panel, with one mesh: POSITION,
NORMAL (area-weighted vertex normals), COLOR_0 (the governing utilisation on the
diverging scale of :func:`interlace.export.utilisation_rgb`, linear RGB as glTF wants)
and ``_UTILISATION`` (the value itself, an application attribute as the spec allows),
and one double-sided material, so a viewer lights and shows both faces of a panel.
A node's ``extras`` hold the panel, the view, its peak utilisation and any warning.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib as g

from .export import (
    UTILISATION_CMAP,
    UTILISATION_VMAX,
    PanelMesh,
    site_origin,
    utilisation_rgb,
    utilisation_warnings,
)
from .result import Result

# Unit quaternion (x, y, z, w) of −90° about x: z-up → y-up.
Z_UP_TO_Y_UP = [-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB transfer function undone (IEC 61966-2-1): glTF's vertex colours are linear."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


class _Buffer:
    """The one binary buffer of a GLB, with a view and an accessor per array."""

    def __init__(self, gltf: g.GLTF2) -> None:
        self.gltf = gltf
        self.data = bytearray()

    def add(self, array: np.ndarray, kind: str, target: int | None, minmax: bool = False) -> int:
        blob = np.ascontiguousarray(array).tobytes()
        self.data += b"\0" * (-len(self.data) % 4)  # accessors align to 4 bytes
        self.gltf.bufferViews.append(
            g.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(blob), target=target)
        )
        self.data += blob
        ctype = g.UNSIGNED_INT if array.dtype == np.uint32 else g.FLOAT
        acc = g.Accessor(
            bufferView=len(self.gltf.bufferViews) - 1,
            componentType=ctype,
            count=len(array) if kind != g.SCALAR or array.ndim == 1 else array.size,
            type=kind,
        )
        if minmax:
            acc.min = array.min(axis=0).tolist()
            acc.max = array.max(axis=0).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def build_gltf(result: Result, view: str, meshes: list[PanelMesh], upright: bool = True) -> g.GLTF2:
    """The glTF document of one view (see the module's docstring). ``upright=False``
    leaves out the root rotation, for a z-up host (the live viewer)."""
    warnings = utilisation_warnings(result, view)
    gltf = g.GLTF2(
        asset=g.Asset(
            generator="interlace",
            extras={
                "units": "m",
                "source_up_axis": "z",
                "root_rotation": "-90 deg about x (z-up to glTF's y-up)" if upright else "none (z-up)",
                "view": view,
                "utilisation_colours": f"{UTILISATION_CMAP}, 0 to 1 (the limit) to {UTILISATION_VMAX}",
            },
        ),
        scene=0,
    )
    gltf.materials.append(
        g.Material(
            name="timber",
            doubleSided=True,  # a thin panel is seen from both sides
            pbrMetallicRoughness=g.PbrMetallicRoughness(
                baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.8
            ),
        )
    )
    buf = _Buffer(gltf)
    children = []
    origin = site_origin([m.vertices for m in meshes]) if meshes else np.zeros(3)
    shift = origin.tolist() if origin.any() else None
    for m in meshes:
        attrs = g.Attributes(
            POSITION=buf.add((m.vertices - origin).astype(np.float32), g.VEC3, g.ARRAY_BUFFER, minmax=True),
            NORMAL=buf.add(m.normals.astype(np.float32), g.VEC3, g.ARRAY_BUFFER),
            COLOR_0=buf.add(
                srgb_to_linear(utilisation_rgb(m.utilisation)).astype(np.float32), g.VEC3, g.ARRAY_BUFFER
            ),
        )
        attrs._UTILISATION = buf.add(m.utilisation.astype(np.float32), g.SCALAR, g.ARRAY_BUFFER)
        indices = buf.add(m.faces.astype(np.uint32).ravel(), g.SCALAR, g.ELEMENT_ARRAY_BUFFER)
        gltf.meshes.append(
            g.Mesh(name=m.name, primitives=[g.Primitive(attributes=attrs, indices=indices, material=0)])
        )
        extras: dict[str, Any] = {
            "panel": m.name,
            "view": view,
            "max_utilisation": float(m.utilisation.max()),
        }
        if m.name in warnings:
            extras["warning"] = warnings[m.name]
        gltf.nodes.append(g.Node(name=m.name, mesh=len(gltf.meshes) - 1, translation=shift, extras=extras))
        children.append(len(gltf.nodes) - 1)
    gltf.nodes.append(
        g.Node(
            name=result.design.name or "interlace",
            rotation=Z_UP_TO_Y_UP if upright else None,
            children=children,
        )
    )
    gltf.scenes.append(g.Scene(name=view, nodes=[len(gltf.nodes) - 1]))
    gltf.buffers.append(g.Buffer(byteLength=len(buf.data)))
    gltf.set_binary_blob(bytes(buf.data))
    return gltf


def glb_bytes(result: Result, view: str, meshes: list[PanelMesh], upright: bool = True) -> bytes:
    """One view as GLB bytes."""
    return b"".join(build_gltf(result, view, meshes, upright).save_to_bytes())


def write_glb(result: Result, view: str, meshes: list[PanelMesh], path: Path) -> None:
    """Writes one view as a GLB file."""
    build_gltf(result, view, meshes).save_binary(str(path))
