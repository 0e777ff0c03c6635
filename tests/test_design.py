"""The design model: defaults, round trip, and one test per class of bad input."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace.design import from_dict, schema

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def base() -> dict:
    return {
        "panels": [
            {
                "name": "A",
                "length": 8.0,
                "width": 0.24,
                "thickness": 0.015,
                "start": [0, 0, 0],
                "end": [6, 0, 0],
            },
            {
                "name": "B",
                "length": 8.0,
                "width": 0.24,
                "thickness": 0.015,
                "start": [3, -3, 0],
                "end": [3, 3, 0],
            },
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
    }


def test_defaults_are_the_papers_timber():
    d = from_dict(base())
    m = d.panels[0].material
    assert (m.E, m.nu, m.rho) == (8.0e9, 0.3, 500.0)
    assert math.isclose(m.G, 8.0e9 / 2.6)
    assert d.panels[0].twist_deg == (0.0, 0.0)
    assert d.overlaps[0].kind == "stacked"
    assert d.gravity is False


def test_conventions_n0_horizontal_and_m2_up():
    p = from_dict(base()).panels[1]  # chord along +y
    assert np.allclose(p.n0, [-1, 0, 0])
    # m2 = t × m1 at the apex (t = chord, m1 = n0) points up
    assert np.allclose(np.cross(p.chord, p.n0), [0, 0, 1])
    assert math.isclose(p.span, 6.0)


def test_round_trip_through_json():
    d = from_dict(base())
    again = from_dict(json.loads(d.to_json()))
    assert again == d


def test_a_design_of_numpy_numbers_writes_its_json():
    # np.float32 and np.int64 validated, then design.to_json() (and result.json) raised
    # "Object of type float32 is not JSON serializable".
    m = interlace.Material(E=np.float32(9e9), nu=np.float64(0.3), rho=np.int64(450))
    a = interlace.Panel("A", np.float32(8.0), np.float32(0.25), np.float64(0.015), np.zeros(3), np.array([6.0, 0, 0]),
                        edges=np.int64(16), twist_deg=np.array([10.0, -10.0], dtype=np.float32), material=m)
    b = interlace.Panel("B", 8.0, 0.25, 0.015, (3, -3, 0), (3, 3, 0), edges=16)
    o = interlace.Overlap("A", "B", handle=np.array([3.0, 0.0, 2.3]), offset=np.float32(0.2))
    d = interlace.Design(panels=(a, b), overlaps=(o,), material=m, handle_tolerance=np.float32(0.1),
                         shell=interlace.design.ShellSettings(rows=np.int64(5)))
    again = from_dict(json.loads(d.to_json()))
    assert again.panels[0].edges == 16 and type(d.panels[0].edges) is int
    assert again.panels[0].length == 8.0 and again.overlaps[0].offset == pytest.approx(0.2)
    assert again.material.rho == 450 and again.shell.rows == 5


def test_per_panel_material_override():
    data = base()
    data["panels"][1]["material"] = {"E": 1.1e10}
    d = from_dict(data)
    assert d.panels[1].material.E == 1.1e10
    assert d.panels[1].material.nu == 0.3
    assert d.panels[0].material.E == 8.0e9


def test_schema_is_valid_json_schema():
    import jsonschema

    jsonschema.Draft202012Validator.check_schema(schema())


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.json")), ids=lambda p: p.name)
def test_examples_validate(path):
    d = interlace.load(path)
    assert d.panels


def _mutate(fn):
    data = copy.deepcopy(base())
    fn(data)
    return data


BAD = [
    ("missing field", lambda d: d["panels"][0].pop("width"), "panels[0]: missing required field 'width'"),
    ("unknown field", lambda d: d["panels"][0].update(lenght=3), "panels[0]: unknown field 'lenght'"),
    ("unknown top field", lambda d: d.update(panel=[]), "(root): unknown field 'panel'"),
    ("nan", lambda d: d["panels"][0].update(length=float("nan")), "panels[0].length: nan is not allowed"),
    ("inf", lambda d: d["panels"][1]["start"].__setitem__(1, float("inf")), "panels[1].start[1]: inf"),
    (
        "negative length",
        lambda d: d["panels"][0].update(length=-8),
        "panels[0].length: -8 is not allowed: must be > 0",
    ),
    (
        "zero width",
        lambda d: d["panels"][0].update(width=0),
        "panels[0].width: 0 is not allowed: must be > 0",
    ),
    ("negative thickness", lambda d: d["panels"][1].update(thickness=-0.01), "panels[1].thickness: -0.01"),
    (
        "thicker than wide",
        lambda d: d["panels"][1].update(thickness=0.5),
        "panels[1].thickness: 0.5 m is thicker",
    ),
    ("E negative", lambda d: d.update(material={"E": -1.0}), "material.E: -1.0 is not allowed: must be > 0"),
    (
        "E in MPa",
        lambda d: d.update(material={"E": 8000}),
        "material.E: 8000 Pa is not a structural material",
    ),
    (
        "nu too big",
        lambda d: d.update(material={"nu": 0.5}),
        "material.nu: 0.5 is not allowed: must be < 0.5",
    ),
    (
        "nu too small",
        lambda d: d.update(material={"nu": -1.0}),
        "material.nu: -1.0 is not allowed: must be > -1",
    ),
    (
        "offset zero",
        lambda d: d["overlaps"][0].update(offset=0),
        "overlaps[0].offset: 0 is not allowed: must be > 0",
    ),
    (
        "span >= length",
        lambda d: d["panels"][0].update(end=[9, 0, 0]),
        "panels[0].end: span |end − start| = 9 m must be shorter than length 8 m",
    ),
    (
        "span zero",
        lambda d: d["panels"][0].update(end=[0, 0, 0]),
        "panels[0].end: [0.0, 0.0, 0.0] coincides with start",
    ),
    ("vertical supports", lambda d: d["panels"][0].update(end=[0, 0, 6]), "vertically above"),
    (
        "too few edges",
        lambda d: d["panels"][0].update(edges=3),
        "panels[0].edges: 3 is not allowed: must be ≥ 6",
    ),
    (
        "too many edges",
        lambda d: d["panels"][0].update(edges=100000),
        "panels[0].edges: 100000 is not allowed: must be ≤ 2000",
    ),
    (
        "edges not integer",
        lambda d: d["panels"][0].update(edges=10.5),
        "panels[0].edges: 10.5 is not of type 'integer'",
    ),
    (
        "duplicate names",
        lambda d: d["panels"][1].update(name="A"),
        "panels[1].name: 'A' is used by panels[0] too",
    ),
    (
        "unknown panel",
        lambda d: d["overlaps"][0].update(under="C"),
        "overlaps[0].under: 'C' is not a panel name",
    ),
    ("self overlap", lambda d: d["overlaps"][0].update(under="A"), "overlaps[0].under: 'A' is also 'over'"),
    (
        "unknown kind",
        lambda d: d["overlaps"][0].update(kind="glued"),
        "overlaps[0].kind: 'glued' is not one of stacked, vertical, proximity",
    ),
    (
        "far handle",
        lambda d: d["overlaps"][0].update(handle=[30, 0, 0]),
        "overlaps[0].handle: [30.0, 0.0, 0.0] is out of reach of panel 'A'",
    ),
    (
        "both ways",
        lambda d: d["overlaps"].append({"over": "B", "under": "A", "handle": [3, 0, 2.3], "offset": 0.2}),
        "overlaps[1]: 'A' > 'B' at overlaps[0] and 'B' > 'A' at overlaps[1] name the same crossing",
    ),
    (
        "twist wrong length",
        lambda d: d["panels"][0].update(twist_deg=[10]),
        "panels[0].twist_deg: [10] must have exactly 2 numbers",
    ),
    (
        "handle not vector",
        lambda d: d["overlaps"][0].update(handle="here"),
        "overlaps[0].handle: 'here' is not of type 'array'",
    ),
    (
        "f_m negative",
        lambda d: d.update(material={"f_m": -1.0}),
        "material.f_m: -1.0 is not allowed: must be > 0",
    ),
    ("f_v zero", lambda d: d.update(material={"f_v": 0}), "material.f_v: 0 is not allowed: must be > 0"),
    ("rho zero", lambda d: d.update(material={"rho": 0}), "material.rho: 0 is not allowed: must be > 0"),
    (
        "handle tolerance",
        lambda d: d.update(handle_tolerance=0),
        "handle_tolerance: 0 is not allowed: must be > 0",
    ),
    (
        "shell mode",
        lambda d: d.update(shell={"mode": "maybe"}),
        "shell.mode: 'maybe' is not one of auto, always, never",
    ),
    ("shell rows", lambda d: d.update(shell={"rows": 1}), "shell.rows: 1 is not allowed: must be ≥ 3"),
    (
        "shell steps",
        lambda d: d.update(shell={"max_steps": 0}),
        "shell.max_steps: 0 is not allowed: must be ≥ 1",
    ),
    ("shell unknown", lambda d: d.update(shell={"steps": 5}), "shell: unknown field 'steps'"),
    (
        "panel material",
        lambda d: d["panels"][1].update(material={"nu": 0.7}),
        "panels[1].material.nu: 0.7 is not allowed: must be < 0.5",
    ),
    ("no panels", lambda d: d.update(panels=[]), "panels: [] should be non-empty"),
    ("gravity not bool", lambda d: d.update(gravity="yes"), "gravity: 'yes' is not of type 'boolean'"),
    (
        "bad torsion",
        lambda d: d.update(material={"torsion": "exact"}),
        "material.torsion: 'exact' is not one of thin_strip, saint_venant",
    ),
]


@pytest.mark.parametrize("name,mutate,message", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_field_and_value(name, mutate, message):
    with pytest.raises(interlace.DesignError) as err:
        from_dict(_mutate(mutate))
    assert message in str(err.value)
    # one line per problem found, each naming its path
    lines = str(err.value).splitlines()
    assert all(": " in line and len(line) < 300 for line in lines)
    assert [f"{p}: {m}" for p, m in err.value.errors] == lines


def test_not_an_object():
    with pytest.raises(interlace.DesignError, match=r"\(root\): \[1, 2\] is not of type 'object'"):
        from_dict([1, 2])


def test_unreadable_files(tmp_path):
    with pytest.raises(interlace.DesignError, match="no such file"):
        interlace.load(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"panels": [}')
    with pytest.raises(interlace.DesignError, match="not valid JSON: .* at line 1 column 13"):
        interlace.load(bad)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(interlace.DesignError, match="cannot read the file"):
        interlace.load(binary)
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(interlace.DesignError, match="cannot read the file: a folder"):
        interlace.load(tmp_path / "dir.json")
