"""The sweep file, its axes and the result store, without a cluster."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import DesignError
from interlace.sweep import paths, store, warm
from interlace.sweep.spec import from_dict, load
from interlace.sweep.worker import run_variant

ROOT = Path(__file__).resolve().parents[1]
TREFOIL = str(ROOT / "examples" / "trefoil.json")


def spec(*axis, **extra):
    return from_dict({"base": TREFOIL, "edges": 16, "shell": "never", "axes": list(axis), **extra})


@pytest.mark.parametrize(
    "data, message",
    [
        ({"base": TREFOIL, "axis": []}, "(root): unknown field 'axis' (did you mean 'axes'?"),
        (
            {"base": TREFOIL, "axes": [{"crossing": {}}]},
            "axes[0]: unknown field 'crossing' (did you mean 'crossings'?",
        ),
        (
            {
                "base": TREFOIL,
                "axes": [{"param": "overlaps[0].offset", "range": {"start": 0, "stop": 1, "nmu": 3}}],
            },
            "axes[0].range: unknown field 'nmu' (did you mean 'num'?",
        ),
        (
            {
                "base": TREFOIL,
                "axes": [{"param": "overlaps[0].offset", "range": {"start": 0.05, "stop": 0.1}}],
            },
            "axes[0].range: needs exactly one of 'num'",
        ),
        (
            {"base": TREFOIL, "axes": [{"crossings": {"orders": "alternate"}}]},
            "axes[0].crossings.orders: 'alternate' is not one of all, alternating, one_way, layered",
        ),
        (
            {"base": TREFOIL, "axes": [{"param": "panels[*].twist_dg[1]", "values": [0]}]},
            "did you mean 'twist_deg'?",
        ),
        ({"base": TREFOIL, "axes": [{"param": "panels[P4].length", "values": [14]}]}, "no item named 'P4'"),
        (
            {"base": TREFOIL, "axes": [{"param": "panels[*].twist_deg[2]", "values": [0]}]},
            "has 2 items, no [2]",
        ),
        ({"base": TREFOIL, "axes": [{"param": "panels[0].name", "values": [0]}]}, "is 'P1', not a number"),
        ({"base": TREFOIL, "axes": [{"param": "material.E", "values": ["x"]}]}, "axes[0].values[0]: 'x'"),
        ({"base": TREFOIL, "axes": [{"crossings": {"overlaps": [3]}}]}, "3 is not an overlap index"),
        ({"base": TREFOIL, "axes": [{"crossings": {"orders": ["01"]}}]}, "'01' has 2 characters"),
        (
            {"base": TREFOIL, "timeout": -1, "axes": [{"crossings": {}}]},
            "timeout: -1 is not allowed: must be > 0",
        ),
        ({"base": "nope.json", "axes": [{"crossings": {}}]}, "nope.json: no such file"),
        # Without bound: 10⁹ evenly spaced values or samples were made before anything ran.
        (
            {"base": TREFOIL, "axes": [{"param": "material.E", "range": {"start": 7e9, "stop": 9e9, "num": 10**9}}]},
            "axes[0].range.num: 1000000000 is not allowed: must be ≤ 100000",
        ),
        (
            {"base": TREFOIL, "axes": [{"sample": {"n": 10**8, "params": {"material.E": [7e9, 9e9]}}}]},
            "axes[0].sample.n: 100000000 is not allowed: must be ≤ 100000",
        ),
        (
            {"base": TREFOIL, "axes": [{"param": "material.E", "values": [float("nan")]}]},
            "axes[0].values[0]: nan is not allowed: numbers must be finite",
        ),
    ],
)
def test_bad_sweep_files_name_the_path_and_value(data, message):
    with pytest.raises(DesignError) as e:
        from_dict(data, ROOT)
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_the_shipped_example_is_valid_and_spans_8_orders_by_3_twists():
    s = load(ROOT / "examples" / "sweeps" / "trefoil.json")
    assert len(s.variants) == 24
    assert {v.columns["order"] for v in s.variants} == {f"{i:03b}" for i in range(8)}
    assert {v.columns["panels[*].twist_deg[1]"] for v in s.variants} == {-30.0, -15.0, 0.0}
    assert len({v.key for v in s.variants}) == 24
    # Stages I and II do not see the crossing order: one layout per end twist.
    assert len({v.rod_key for v in s.variants}) == 3


def test_crossing_orders_swap_over_and_under_and_keep_the_rest():
    s = spec({"crossings": {"overlaps": [1]}})
    assert [v.columns["order"] for v in s.variants] == ["0", "1"]
    base, swapped = s.variants[0].design["overlaps"], s.variants[1].design["overlaps"]
    assert (base[1]["over"], base[1]["under"]) == (swapped[1]["under"], swapped[1]["over"])
    assert base[0] == swapped[0] and base[2] == swapped[2]
    assert s.variants[1].columns["order_label"] == "P3>P2"


def test_families_of_the_trefoil():
    def orders(family):
        return [v.columns["order"] for v in spec({"crossings": {"orders": family}}).variants]

    # The base is the alternating trefoil; its mirror swaps every crossing.
    assert orders("alternating") == ["000", "111"]
    # A pile of three panels: the 3! = 6 orders without a cycle.
    assert orders("layered") == ["001", "010", "011", "100", "101", "110"]
    assert sorted(orders("one_way")) == ["001", "110"]


def test_rotation_folding_of_the_trefoil():
    s = spec({"crossings": {"fold": "rotation"}})
    kept = {v.columns["order"]: v.columns["order_multiplicity"] for v in s.variants}
    # The 120° rotations map 001 → 100 → 010 (and 011 → 101 → 110); 000 and 111 are fixed.
    assert kept == {"000": 1, "001": 3, "011": 3, "111": 1}
    assert sum(kept.values()) == 8
    # Twisted ends make the trefoil chiral: its handles are not mirror images, so
    # "mirror" folds nothing more.
    assert len(spec({"crossings": {"fold": "mirror"}}).variants) == 4


def test_folding_needs_equal_panels():
    d = interlace.load(TREFOIL).to_dict()
    d["panels"][1]["twist_deg"] = [-15, -25]
    s = from_dict({"base": d, "axes": [{"crossings": {"fold": "rotation"}}]})
    assert len(s.variants) == 8


def test_parameter_paths_set_every_selected_field():
    d = interlace.load(TREFOIL).to_dict()
    locs = paths.resolve("panels[*].twist_deg[1]", d, "x")
    assert locs == [
        ("panels", 0, "twist_deg", 1),
        ("panels", 1, "twist_deg", 1),
        ("panels", 2, "twist_deg", 1),
    ]
    assert paths.resolve("panels[P2].length", d, "x") == [("panels", 1, "length")]
    assert paths.resolve("overlaps[-1].offset", d, "x") == [("overlaps", 2, "offset")]
    s = spec({"param": "panels[P2].material.E", "values": [9e9]}, {"param": "material.f_m", "values": [30e6]})
    design = interlace.design.from_dict(s.variants[0].design)
    assert design.panels[1].material.E == 9e9 and design.panels[0].material.E == 8e9
    assert all(p.material.f_m == 30e6 for p in design.panels if p.name != "P2")


def test_ranges_and_samples():
    s = spec({"param": "overlaps[*].offset", "range": {"start": 0.05, "stop": 0.08, "step": 0.01}})
    assert np.allclose([v.columns["overlaps[*].offset"] for v in s.variants], [0.05, 0.06, 0.07, 0.08])
    params = {"panels[P1].length": [13.5, 14.5], "overlaps[*].offset": [0.05, 0.1]}
    lhs = spec({"sample": {"method": "latin_hypercube", "n": 8, "seed": 4, "params": params}})
    x = np.array([[v.columns[c] for c in params] for v in lhs.variants])
    # Latin hypercube: one point in each of the 8 strata of every parameter.
    for j, (lo, hi) in enumerate(params.values()):
        strata = np.floor((x[:, j] - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8))
    again = spec({"sample": {"method": "latin_hypercube", "n": 8, "seed": 4, "params": params}})
    assert [v.key for v in again.variants] == [v.key for v in lhs.variants]
    rnd = spec({"sample": {"method": "random", "n": 5, "seed": 1, "params": params}})
    assert len(rnd.variants) == 5
    assert all(v.design["panels"][0]["length"] == v.columns["panels[P1].length"] for v in rnd.variants)


def test_a_sample_of_the_product():
    full = spec({"crossings": {}}, {"param": "panels[*].twist_deg[1]", "values": [-30, -15, 0]})
    part = from_dict(
        {
            "base": TREFOIL,
            "edges": 16,
            "shell": "never",
            "axes": [{"crossings": {}}, {"param": "panels[*].twist_deg[1]", "values": [-30, -15, 0]}],
            "combine": {"sample": 7, "seed": 2},
        }
    )
    assert len(part.variants) == 7
    assert {v.key for v in part.variants} <= {v.key for v in full.variants}


def test_invalid_points_are_failed_variants_with_their_error(tmp_path):
    s = spec({"param": "material.E", "values": [1e3, 5e5]})
    assert all(v.design is None for v in s.variants)
    assert "1000 Pa is not a structural material" in s.variants[0].error
    # Nothing to solve: no cluster starts, and the table holds both failures.
    df = interlace.sweep(s.raw, tmp_path, progress=None)
    assert list(df["status"]) == ["failed", "failed"]
    assert df["error"].str.contains("material.E").all()


def _task(v, out, timeout=300.0, warm_start=True, settings=None):
    return {
        "index": v.index,
        "key": v.key,
        "columns": v.columns,
        "design": v.design,
        "settings": settings or {"stages": ["I", "II", "III"], "ipopt": {}, "shell": "never"},
        "rod_key": v.rod_key,
        "warm_start": warm_start,
        "timeout": timeout,
        "out": str(out),
    }


def test_a_variant_past_its_timeout_is_recorded(tmp_path):
    v = spec({"crossings": {"orders": ["000"]}}).variants[0]
    row = run_variant(_task(v, tmp_path, timeout=1e-6))
    assert row["status"] == "timeout" and "timeout" in row["error"]
    stored = store.read_summary(tmp_path, v.key)
    assert stored["status"] == "timeout"
    assert not (store.variant_dir(tmp_path, v.key) / "result.json").exists()


def test_warm_started_stage_three_matches_the_pipeline(tmp_path, monkeypatch):
    """Stage III from saved Stage II shapes lands on the pipeline's equilibrium, and a
    variant that reuses them gives the very numbers of one that solved them."""
    s = spec({"crossings": {"orders": ["000", "011"]}})
    cold = [run_variant(_task(v, tmp_path / "cold", warm_start=False)) for v in s.variants]
    first, second = (run_variant(_task(v, tmp_path / "warm")) for v in s.variants)
    assert (first["warm_start"], second["warm_start"]) == (False, True)
    again = run_variant(_task(s.variants[0], tmp_path / "again"))
    for c, w in zip(cold, (first, second), strict=True):
        assert w["status"] == c["status"] == "ok"
        assert w["energy_III"] == pytest.approx(c["energy_III"], rel=1e-10)
        assert w["max_bending_utilisation"] == pytest.approx(c["max_bending_utilisation"], rel=1e-5)
    # The clamps carry the end frames (the edges' own frames are only a start): Stage III
    # of the rebuilt state without them, or with Stage I's untwisted clamps, lands elsewhere.
    design = interlace.design.from_dict(s.variants[0].design)
    rods = warm.load_rod_stages(tmp_path / "warm" / "warm" / f"{s.variants[0].rod_key}.json")
    untwisted = dataclasses.replace(design, panels=[dataclasses.replace(p, twist_deg=(0.0, 0.0)) for p in design.panels])
    for clamps in ({}, warm.rebuilt_clamps(untwisted, rods["I"])):
        monkeypatch.setattr(warm, "rebuilt_clamps", lambda *_a, c=clamps: c)
        res = warm.solve_from_rod_stages(design, rods, {}, None, "never", True)
        assert abs(res.stages["III"].energy["total"] - cold[0]["energy_III"]) > 1e-3 * cold[0]["energy_III"]
    monkeypatch.undo()
    # Solving Stages I and II again gives the bits the warm file holds.
    out = tmp_path / "again" / "variants" / s.variants[0].key / "result.json"
    ref = tmp_path / "warm" / "variants" / s.variants[0].key / "result.json"
    a, b = (json.loads(f.read_text())["stages"]["III"] for f in (out, ref))
    a.pop("ipopt"), b.pop("ipopt")  # timings
    assert a == b
    assert again["energy_III"] == first["energy_III"]


def test_store_writes_a_variant_once(tmp_path):
    row = {"variant": 0, "key": "k", "status": "ok"}
    assert store.write_variant(tmp_path, "k", row, None, {"a": 1})
    assert not store.write_variant(tmp_path, "k", dict(row, status="failed"), None, None)
    assert store.read_summary(tmp_path, "k")["status"] == "ok"
    (tmp_path / "variants" / ".staging-x-1").mkdir()
    assert store.clean_staging(tmp_path) == 1
    assert sorted(p.name for p in (tmp_path / "variants").iterdir()) == ["k"]


def test_cli_refuses_nan_in_a_sweep_file_with_exit_2(tmp_path):
    # json.loads read NaN, and the run ended as an internal error (exit 1).
    import subprocess
    import sys

    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps({"base": TREFOIL, "axes": [{"param": "material.E", "values": [0.0]}]}).replace("0.0", "NaN"))
    r = subprocess.run(
        [sys.executable, "-m", "interlace", "sweep", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == f"error: {bad}: NaN is not allowed: JSON numbers must be finite"


def test_cli_prints_the_sweep_schema_and_rejects_a_bad_file(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "interlace", "sweep", "schema"], capture_output=True, text=True)
    assert r.returncode == 0 and json.loads(r.stdout)["title"] == "interlace sweep"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"base": TREFOIL, "axes": [{"param": "overlaps[0].ofset", "values": [0.1]}]}))
    r = subprocess.run(
        [sys.executable, "-m", "interlace", "sweep", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: axes[0].param: 'overlaps[0].ofset': no field 'ofset' in overlaps[0] "
        "(fields here: connector_diameter, handle, kind, offset, over, under); did you mean 'offset'?"
    ]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"workers": -2}, "workers: -2 is not allowed"),  # started no cluster and waited for ever
        ({"workers": 0}, "workers: 0 is not allowed"),
        ({"memory_limit": "abc"}, "memory_limit: 'abc' is not a memory size"),  # was an internal error
        ({"timeout": -1.0}, "timeout: -1.0 is not allowed"),
        ({"timeout": float("nan")}, "timeout: nan is not allowed"),
    ],
)
def test_bad_cluster_and_timeout_arguments_are_refused_before_anything_starts(tmp_path, kw, message):
    spec = {"base": TREFOIL, "edges": 8, "shell": "never", "axes": [{"param": "material.E", "values": [8e9]}]}
    with pytest.raises(DesignError, match=re.escape(message)):
        interlace.sweep(spec, tmp_path / "o", progress=None, **kw)
    assert not (tmp_path / "o").exists()
