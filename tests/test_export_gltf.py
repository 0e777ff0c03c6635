"""The GLB files open upright (y-up by the glTF spec), lit (normals, a double-sided
material), coloured by utilisation, one named node per panel; final.glb is the final
geometry. Read back with pygltflib and trimesh, checked against the Result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh
from export_case import rods, shelled, site

from interlace.export import panel_meshes, rod_utilisation, views, write_meshes
from interlace.gltf import Z_UP_TO_Y_UP, srgb_to_linear


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    out = {}
    for name, result in (("rods", rods()), ("shelled", shelled())):
        d = tmp_path_factory.mktemp(name)
        write_meshes(result, d)
        out[name] = d
    return out


def _accessor(g: pygltflib.GLTF2, index: int) -> np.ndarray:
    acc = g.accessors[index]
    view = g.bufferViews[acc.bufferView]
    blob = g.binary_blob()
    dtype = np.uint32 if acc.componentType == pygltflib.UNSIGNED_INT else np.float32
    width = {"SCALAR": 1, "VEC3": 3}[acc.type]
    data = np.frombuffer(blob, dtype, count=acc.count * width, offset=view.byteOffset + (acc.byteOffset or 0))
    return data.reshape(acc.count, width) if width > 1 else data


def test_one_glb_per_view_and_final_is_the_shells_geometry(written):
    assert {p.stem for p in written["rods"].glob("*.glb")} == {"I", "II", "III", "final"}
    assert {p.stem for p in written["shelled"].glob("*.glb")} == {"I", "II", "III", "shell", "final"}
    result = shelled()
    g = pygltflib.GLTF2().load(str(written["shelled"] / "final.glb"))
    for node in g.nodes[:-1]:
        k = result.design.panel_index(node.name)
        pos = _accessor(g, g.meshes[node.mesh].primitives[0].attributes.POSITION)
        tp = np.asarray(result.shell["mesh"]["triangle_panels"])
        used = np.unique(np.asarray(result.shell["mesh"]["triangles"])[tp == k])
        assert np.allclose(pos, np.asarray(result.shell["mesh"]["vertices"])[used], atol=1e-6)
    # Without a shell stage the final geometry is stage III's strip.
    g = pygltflib.GLTF2().load(str(written["rods"] / "final.glb"))
    pos = _accessor(g, g.meshes[0].primitives[0].attributes.POSITION)
    assert len(pos) == 2 * len(rods().stages["III"].panels[0].vertices)


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_glb_stands_upright_in_a_y_up_viewer(written, case):
    result = rods() if case == "rods" else shelled()
    for view in views(result):
        scene = trimesh.load(written[case] / f"{view}.glb", force="scene")
        lo, hi = scene.bounds
        top = max(float(m.centreline[:, 2].max()) for m in panel_meshes(result, view))
        # Up is +y: the supports stand on y = 0 and the arches rise to their apex in y.
        assert hi[1] == pytest.approx(top, abs=0.15)  # the apex plus half a panel's width at most
        assert lo[1] > -0.15
        # Plan coordinates: x stays, y of the design becomes −z.
        assert lo[0] == pytest.approx(-0.0, abs=0.2) and hi[0] == pytest.approx(6.0, abs=0.2)
        assert -hi[2] == pytest.approx(-3.0, abs=0.2) and -lo[2] == pytest.approx(3.0, abs=0.2)
    g = pygltflib.GLTF2().load(str(written[case] / "final.glb"))
    root = g.nodes[g.scenes[g.scene].nodes[0]]
    assert root.rotation == pytest.approx(Z_UP_TO_Y_UP)
    assert root.name == "crossing"


def test_nodes_are_named_panels_with_normals_colours_and_a_double_sided_material(written):
    result = shelled()
    for view in views(result):
        g = pygltflib.GLTF2().load(str(written["shelled"] / f"{view}.glb"))
        assert [g.nodes[i].name for i in g.nodes[-1].children] == ["A", "B"]
        assert [m.name for m in g.meshes] == ["A", "B"]
        expected = panel_meshes(result, view)
        for node, pm in zip([g.nodes[i] for i in g.nodes[-1].children], expected, strict=True):
            prim = g.meshes[node.mesh].primitives[0]
            assert g.materials[prim.material].doubleSided is True
            pos = _accessor(g, prim.attributes.POSITION)
            normals = _accessor(g, prim.attributes.NORMAL)
            faces = _accessor(g, prim.indices).reshape(-1, 3)
            assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
            # The normals agree with the faces' winding, and point up (+z) at the apex.
            tri = trimesh.Trimesh(pos, faces, process=False)
            assert np.all(np.einsum("ij,ij->i", tri.vertex_normals, normals) > 0.9)
            apex = int(np.argmax(pos[:, 2]))
            assert normals[apex, 2] > 0.9
            util = _accessor(g, prim.attributes._UTILISATION)
            assert util.max() == pytest.approx(node.extras["max_utilisation"], rel=1e-6)
            assert np.allclose(util, pm.utilisation, rtol=1e-6)
            colours = _accessor(g, prim.attributes.COLOR_0)
            assert colours.shape == (len(pos), 3) and colours.min() >= 0 and colours.max() <= 1
            # Over the limit is red, well under it blue (linear RGB).
            over, under = util > 1.5, util < 0.5
            assert np.all(colours[over, 0] > colours[over, 2])
            assert np.all(colours[under, 2] > colours[under, 0])
            assert node.extras["panel"] == node.name and node.extras["view"] == view


def test_utilisation_on_a_rod_view_is_the_stage_stress_over_strength():
    result = rods()
    u = rod_utilisation(result, "III")
    for k, (panel, state) in enumerate(zip(result.design.panels, result.stages["III"].panels, strict=True)):
        s = state.stresses(panel)
        bending = (s["weak_axis_bending"] + s["strong_axis_bending"]) / panel.material.f_m
        torsion = s["torsional_shear"] / panel.material.f_v
        assert u[k].max() == pytest.approx(max(bending.max(), torsion.max()), rel=1e-12)
    mesh = panel_meshes(result, "III")[0]
    # The strip's two rows carry the value of the centreline vertex between them.
    n = len(result.stages["III"].panels[0].vertices)
    assert np.allclose(mesh.utilisation[:n], u[0]) and np.allclose(mesh.utilisation[n:], u[0])


def test_srgb_to_linear_is_the_standard_curve():
    assert srgb_to_linear(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 0.21404, 1.0], abs=1e-5)


def test_site_coordinates_keep_the_panel_width(tmp_path):
    # At a UTM northing of 5e6 m single precision steps 0.5 m: the 0.24 m wide panels
    # were flat lines across their width. The vertices are now relative to a whole-km
    # origin that the panel nodes' translations (double, in JSON) add back.
    result = site()
    write_meshes(result, tmp_path)
    g = pygltflib.GLTF2().load(str(tmp_path / "final.glb"))
    meshes = {m.name: m for m in panel_meshes(result, "final")}
    for node in g.nodes[:-1]:
        assert node.translation == [500_000.0, 5_000_000.0, 0.0]
        pos = _accessor(g, g.meshes[node.mesh].primitives[0].attributes.POSITION)
        assert np.abs(pos + np.asarray(node.translation) - meshes[node.name].vertices).max() < 5e-5  # 300 m up
    scene = trimesh.load(tmp_path / "final.glb", force="scene")
    lo, hi = scene.bounds  # y-up: the design's y is −z
    assert -lo[2] == pytest.approx(5_000_003.0, abs=0.2) and -hi[2] == pytest.approx(4_999_997.0, abs=0.2)
    assert lo[1] == pytest.approx(300.0, abs=0.15)
    # Near the origin nothing moves: no translation, vertices as in result.json.
    write_meshes(rods(), tmp_path / "rods")
    g = pygltflib.GLTF2().load(str(tmp_path / "rods" / "final.glb"))
    assert all(n.translation is None for n in g.nodes)
