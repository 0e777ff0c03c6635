"""The .3dm files, read back with rhino3dm: units, one layer per panel, named objects,
user strings, closed solids, and geometry that is result.json's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rhino3dm as r3
from export_case import rods, shelled

from interlace.export import panel_meshes, views, write_meshes
from interlace.fabrication import connectors


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    out = {}
    for name, result in (("rods", rods()), ("shelled", shelled())):
        d = tmp_path_factory.mktemp(name)
        result.save(d)
        write_meshes(result, d / "meshes")
        out[name] = d
    return out


def _bbox(geometry) -> np.ndarray:
    b = geometry.GetBoundingBox()
    return np.array([[b.Min.X, b.Min.Y, b.Min.Z], [b.Max.X, b.Max.Y, b.Max.Z]])


def _centreline(geometry) -> np.ndarray:
    return np.array([[p.X, p.Y, p.Z] for p in (geometry.Point(i) for i in range(geometry.PointCount))])


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_3dm_layers_objects_and_names(written, case):
    result = rods() if case == "rods" else shelled()
    assert {p.stem for p in (written[case] / "meshes").glob("*.3dm")} == set(views(result))
    marks = connectors(result)
    for view in views(result):
        f = r3.File3dm.Read(str(written[case] / "meshes" / f"{view}.3dm"))
        assert f.Settings.ModelUnitSystem == r3.UnitSystem.Meters
        layers = [layer.Name for layer in f.Layers]
        assert layers == [p.name for p in result.design.panels]
        by_layer: dict[str, list] = {name: [] for name in layers}
        for obj in f.Objects:
            by_layer[layers[obj.Attributes.LayerIndex]].append(obj)
        for name, objs in by_layer.items():
            names = {o.Attributes.Name: o for o in objs}
            expected = {f"{name} centreline", f"{name} mid-surface", f"{name} solid"}
            expected |= {f"{name} support start", f"{name} support end"}
            expected |= {f"{name} connector {c.overlap} {c.role}" for c in marks[name]}
            assert set(names) == expected and len(objs) == len(expected)
            assert isinstance(names[f"{name} centreline"].Geometry, r3.PolylineCurve)
            assert isinstance(names[f"{name} mid-surface"].Geometry, r3.Mesh)
            solid = names[f"{name} solid"].Geometry
            assert solid.IsClosed and solid.IsManifold(True)[0]
            for o in objs:
                assert o.Attributes.GetUserString("panel") == name
                assert o.Attributes.GetUserString("stage") == view
                u = float(o.Attributes.GetUserString("utilisation"))
                pm = next(m for m in panel_meshes(result, view) if m.name == name)
                assert u == pytest.approx(pm.utilisation.max(), rel=1e-5)


@pytest.mark.parametrize("case", ["rods", "shelled"])
def test_3dm_geometry_is_that_of_result_json(written, case):
    saved = json.loads((written[case] / "result.json").read_text(encoding="utf-8"))
    stages = saved["stages"]
    result = rods() if case == "rods" else shelled()
    for view in views(result):
        if view in ("I", "II", "III"):
            lines = [p["vertices"] for p in stages[view]["panels"]]
        elif "panels" in stages.get("shell", {}):
            lines = [p["vertices"] for p in stages["shell"]["panels"]]
        else:
            lines = [p["vertices"] for p in stages["III"]["panels"]]
        f = r3.File3dm.Read(str(written[case] / "meshes" / f"{view}.3dm"))
        objs = {o.Attributes.Name: o.Geometry for o in f.Objects}
        for dp, line in zip(saved["design"]["panels"], lines, strict=True):
            name, t, w = dp["name"], dp["thickness"], dp["width"]
            line = np.asarray(line)
            assert np.allclose(_centreline(objs[f"{name} centreline"]), line, atol=1e-12)
            # The curve's bounding box is result.json's; the mid-surface is that plus at
            # most half a width each way, the solid the mid-surface plus half a thickness.
            assert np.allclose(_bbox(objs[f"{name} centreline"]), [line.min(0), line.max(0)], atol=1e-9)
            mid, solid = _bbox(objs[f"{name} mid-surface"]), _bbox(objs[f"{name} solid"])
            assert np.all(mid[0] >= line.min(0) - w / 2 - 1e-9) and np.all(
                mid[1] <= line.max(0) + w / 2 + 1e-9
            )
            assert np.all(solid[0] <= mid[0] + 1e-12) and np.all(solid[1] >= mid[1] - 1e-12)
            assert np.all(solid[0] >= mid[0] - t / 2 - 1e-9) and np.all(solid[1] <= mid[1] + t / 2 + 1e-9)
            start = objs[f"{name} support start"].Location
            assert [start.X, start.Y, start.Z] == pytest.approx(dp["start"], abs=1e-6)
        # Connectors sit on their panel's centreline at the coupled vertex; in a rod view
        # the two ends of a stacked coupling are the offset apart.
        if view in ("III",):
            for j, o in enumerate(stages["III"]["overlaps"]):
                a = objs[f"{o['over']} connector {j} over"].Location
                b = objs[f"{o['under']} connector {j} under"].Location
                assert a.DistanceTo(b) == pytest.approx(o["distance"], rel=1e-6)


def test_solid_is_the_mid_surface_thickened_along_its_normals():
    from interlace.export import thicken

    m = panel_meshes(rods(), "III")[0]
    v, f = thicken(m.vertices, m.faces, m.normals, m.thickness)
    n = len(m.vertices)
    assert np.allclose(v[:n] - v[n:], m.thickness * m.normals)
    # Closed and consistently oriented: every edge is used once in each direction.
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    as_set = {tuple(e) for e in edges.tolist()}
    assert len(as_set) == len(edges) and all((b, a) in as_set for a, b in as_set)
    # Outward: the signed volume is positive and is area × thickness.
    tri = v[f]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    area = (
        0.5
        * np.linalg.norm(
            np.cross(*(m.vertices[m.faces][:, k] - m.vertices[m.faces][:, 0] for k in (1, 2))), axis=1
        ).sum()
    )
    assert volume == pytest.approx(area * m.thickness, rel=0.02)
