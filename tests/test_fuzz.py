"""Property-based fuzzing of design files (hypothesis): any mutation of a good design
is either solved (exit 0), refused as a design error (exit 2) or reported as a solver
failure (exit 3) — never an internal error (exit 1) or a traceback."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from interlace import cli

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def base() -> dict[str, Any]:
    return {
        "name": "pair",
        "gravity": False,
        "material": {"E": 8.0e9, "nu": 0.3, "rho": 500.0},
        "panels": [
            {"name": "A", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [0, 0, 0], "end": [6, 0, 0],
             "edges": 10, "twist_deg": [20, -10]},
            {"name": "B", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [3, -3, 0], "end": [3, 3, 0],
             "edges": 10, "twist_deg": [-20, -10]},
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2, "kind": "stacked"}],
    }


def paths(x: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(x, dict):
        for k, v in x.items():
            out += paths(v, (*prefix, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            out += paths(v, (*prefix, i))
    return out


PATHS = paths(base())

values = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1e-300, 1e-100, 1e-12, 1e12, 1e300, -1e300, 360.0, 720.0, 1e7]),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=12),
    st.sampled_from(["$", "\\", "I", "A", "B", "", "x" * 120, "a\x00b"]),
    st.booleans(),
    st.none(),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=4),
    st.just({}),
)

mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(PATHS), values),
    st.tuples(st.just("delete"), st.sampled_from(PATHS), st.none()),
    st.tuples(st.just("add"), st.sampled_from([(), ("panels", 0), ("overlaps", 0), ("material",)]), st.text(max_size=8)),
    st.tuples(st.just("scale"), st.sampled_from([p for p in PATHS if isinstance(p[-1], int) or p[-1] in ("length", "width", "thickness", "offset")]), st.sampled_from([0.5, 0.99, 1.01, 2.0, -1.0, 1e5])),
)


def apply(doc: dict[str, Any], m: tuple) -> dict[str, Any]:
    doc = copy.deepcopy(doc)
    kind, path, value = m
    parent: Any = doc
    for key in path[:-1]:
        parent = parent[key]
    if kind == "add":
        target = doc
        for key in path:
            target = target[key]
        target[value or "extra"] = 1
    elif kind == "delete":
        del parent[path[-1]]
    elif kind == "set":
        parent[path[-1]] = value
    elif isinstance(parent[path[-1]], int | float) and not isinstance(parent[path[-1]], bool):
        scaled = parent[path[-1]] * value
        if math.isfinite(scaled):  # no JSON file holds an overflow to infinity
            parent[path[-1]] = scaled
    return doc


def check(argv: list[str], capsys) -> int:
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code in (0, 2, 3), err
    assert "Traceback" not in err and "internal error" not in err and "panicked" not in err, err
    assert "Warning" not in err, err  # numpy RuntimeWarnings are not for users
    if code == 2:
        assert err.startswith("error: ") and all(len(line) < 500 for line in err.splitlines())
    return code


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(mutation, min_size=1, max_size=3))
# found by CI: a panel set to 1.8e298 and scaled twice by 1e5 overflowed in this test's
# own json.dumps, before the CLI was reached
@example([("set", ("panels", 0), 1.797693134862316e298), ("scale", ("panels", 0), 1e5), ("scale", ("panels", 0), 1e5)])
def test_validate_never_crashes(tmp_path, capsys, mutations):
    doc = base()
    for m in mutations:
        try:
            doc = apply(doc, m)
        except (KeyError, IndexError, TypeError):
            pass  # the path went away with an earlier mutation
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc, allow_nan=False))
    check(["validate", str(path)], capsys)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.tuples(st.just("scale"), st.sampled_from([p for p in PATHS if isinstance(p[-1], int) or p[-1] in ("length", "width", "thickness", "offset")]), st.sampled_from([0.5, 0.9, 1.1, 2.0, -1.0, 1e5])))
def test_runs_end_in_0_2_or_3(tmp_path, capsys, m):
    doc = apply(base(), m)
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc, allow_nan=False))
    check(["run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--shell", "never", "--ipopt", "max_iter=200"], capsys)
