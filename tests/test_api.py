"""The Python API: docs/api.md's code runs as written, and the typed result."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace.result import ShellStage

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"


def test_the_api_page_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 4
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102 — the documentation's own code
    out = capsys.readouterr().out
    assert "panels[0].end: span |end − start| = 6 m must be shorter than length 5 m" in out
    assert namespace["energies"][30.0] > namespace["energies"][0.0]


@pytest.fixture(scope="module")
def result():
    a = interlace.Panel("A", 8.0, 0.24, 0.015, (0, 0, 0), (6, 0, 0), edges=14, twist_deg=(20, -10))
    b = interlace.Panel("B", 8.0, 0.24, 0.015, (3, -3, 0), (3, 3, 0), edges=14, twist_deg=(-20, -10))
    d = interlace.Design(panels=(a, b), overlaps=(interlace.Overlap("A", "B", (3, 0, 2.3), 0.2),))
    return interlace.solve(d, shell="always")


def test_every_stage_holds_numpy_arrays(result):
    for stage in result.stages.values():
        for p in stage.panels:
            assert isinstance(p.vertices, np.ndarray) and p.vertices.shape == (15, 3)
    sh = result.shell
    assert isinstance(sh, ShellStage) and sh.ran
    assert isinstance(sh.vertices, np.ndarray) and sh.vertices.shape[1] == 3
    assert all(isinstance(c, np.ndarray) for c in sh.centrelines)
    assert sh.triangles is not None and sh.triangles.max() < len(sh.vertices)
    # the final vertices are the shell's; `final` stays the last rod stage, `final_stage` says which
    assert result.final.name == "III" and result.final_stage == "shell"
    assert np.array_equal(result.final_vertices()[0], sh.centrelines[0])


def test_reactions_and_connector_forces_are_numpy_and_json_lists(result, tmp_path):
    for stage in result.stages.values():
        for r in stage.reactions:
            for end in ("start", "end"):
                for key in ("force", "moment"):
                    v = r[end][key]
                    assert isinstance(v, np.ndarray) and v.shape == (3,) and v.dtype == float
    overlaps = result.stages["III"].overlaps
    assert overlaps
    for o in overlaps:
        for key in ("connector_force", "connector_moment", "connector_force_under", "connector_moment_under"):
            assert isinstance(o[key], np.ndarray) and o[key].shape == (3,)
    # result.json holds lists (plain JSON), and loading it gives numpy again
    d = result.to_dict()
    assert isinstance(d["stages"]["III"]["reactions"][0]["start"]["force"], list)
    assert isinstance(d["stages"]["III"]["overlaps"][0]["connector_force"], list)
    result.save(tmp_path)
    again = interlace.Result.load(tmp_path)
    st = again.stages["III"]
    assert isinstance(st.reactions[0]["start"]["force"], np.ndarray)
    assert np.array_equal(st.reactions[0]["start"]["force"], result.stages["III"].reactions[0]["start"]["force"])
    assert isinstance(st.overlaps[0]["connector_force"], np.ndarray)
    assert isinstance(again.shell, ShellStage) and isinstance(again.shell.vertices, np.ndarray)


def test_shell_stage_round_trips_and_reads_like_its_dict(result):
    d = result.shell.to_dict()
    again = ShellStage.from_dict(json.loads(json.dumps(d)))
    assert again.to_dict() == d
    assert result.shell["intersections"] == sh_int(result) and "mesh" in result.shell
    assert list(result.shell.keys()) == list(d.keys())


def sh_int(result):
    return result.shell.intersections


def test_meshes_stresses_and_utilisation(result):
    meshes = result.meshes()
    assert [m[0] for m in meshes] == ["A", "B"]
    assert all(v.shape[1] == 3 and f.shape[1] == 3 for _, v, f in meshes)
    rod = result.meshes("III")
    assert len(rod) == 2
    with pytest.raises(KeyError, match="not in this result"):
        result.meshes("IV")
    s = result.stresses()
    u = result.utilisation()
    assert set(s) == set(u) == {"A", "B"}
    a = result.design.panels[0]
    assert np.allclose(u["A"]["bending"], (s["A"]["weak_axis_bending"] + s["A"]["strong_axis_bending"]) / a.material.f_m)
    assert u["A"]["torsion"].max() > 0


def test_a_stage_not_run_is_a_key_error_naming_the_stages_run(result):
    # Was a bare KeyError('III') from stresses/utilisation/force_balance of a partial run.
    partial = interlace.Result(result.design, {"I": result.stages["I"]})
    for call in (partial.stresses, partial.utilisation, partial.force_balance, partial.balance_warnings):
        with pytest.raises(KeyError, match=r"'III' is not a rod stage of this result \(stages: I\)"):
            call("III")
        with pytest.raises(KeyError, match="the shell stage reports no stresses"):
            call("shell")
    assert set(partial.stresses()) == {"A", "B"} and partial.final_stage == "I"


def test_strict_json_for_infinite_clearance(tmp_path, result):
    import dataclasses

    far = dataclasses.replace(result, shell=dataclasses.replace(result.shell, min_clearance=math.inf, _keys=None))
    path = far.save(tmp_path)

    def refuse(name):
        raise AssertionError(name)

    doc = json.loads(path.read_text(), parse_constant=refuse)
    assert doc["stages"]["shell"]["min_clearance"] is None
    assert interlace.Result.load(tmp_path).shell.min_clearance == math.inf


def test_validate_is_public_and_checks_a_mutated_design(result):
    d = result.design
    assert interlace.validate(d) is d
    object.__setattr__(d.panels[0], "width", float("nan"))  # bypassing the frozen dataclass
    try:
        with pytest.raises(interlace.DesignError, match=r"panels\[0\]\.width: nan"):
            interlace.solve(d)
    finally:
        object.__setattr__(d.panels[0], "width", 0.24)


def test_a_shell_failure_is_not_called_an_ipopt_status():
    e = interlace.SolveError("shell", -1, "3 crossing triangle pairs remain", "Raise shell.max_steps.")
    assert "IPOPT" not in str(e) and "3 crossing triangle pairs remain" in str(e)
    assert "IPOPT status 2" in str(interlace.SolveError("III", 2, "Infeasible", ""))


def test_force_balance_is_checked(result):
    import dataclasses

    a = interlace.Panel("A", 8.0, 0.24, 0.015, (0, 0, 0), (6, 0, 0), edges=14, twist_deg=(20, -10))
    for gravity in (False, True):
        r = interlace.solve(interlace.Design(panels=(a,), gravity=gravity), stages=("I", "II"))
        assert max(r.force_balance().values()) < 1e-6 * max(
            np.linalg.norm(r.final.reactions[0]["start"]["force"]), 1.0
        )
        assert r.balance_warnings() == []
    # a connector force that does not balance is reported
    st = result.final
    bad = dataclasses.replace(
        st, overlaps=[dict(o, connector_force=list(np.add(o["connector_force"], [50.0, 0, 0]))) for o in st.overlaps]
    )
    wrong = dataclasses.replace(result, stages=dict(result.stages, III=bad))
    # |ΣF| moves by the 50 N added, up to the residual it had (triangle inequality)
    assert abs(wrong.force_balance()["A"] - 50.0) <= result.force_balance()["A"] + 1e-6
    assert any("'A'" in w and "do not balance" in w for w in wrong.balance_warnings())


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"x": 1}, "not a result.json of interlace: it has no field 'stages'"),
        ({"stages": {}, "design": {}}, "design: (root): missing required field 'panels'"),
        ("[1, 2", "not a result.json: not valid JSON"),
    ],
)
def test_a_file_that_is_not_a_result_is_named_with_what_is_missing(tmp_path, doc, message):
    (tmp_path / "result.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(interlace.DesignError, match=re.escape(message)):
        interlace.Result.load(tmp_path)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_ipopt_option_is_a_design_error_naming_it(value):
    # IPOPT takes nan and inf for a tolerance and runs on as if it were not given.
    d = interlace.load(Path(__file__).resolve().parent.parent / "examples" / "fig2-zero-twist.json")
    with pytest.raises(interlace.DesignError, match=r"ipopt_options\.tol: .* is not a finite number"):
        interlace.solve(d, ipopt_options={"tol": value})


def test_a_stage_in_lower_case_is_suggested_in_upper_case():
    d = interlace.load(Path(__file__).resolve().parent.parent / "examples" / "fig2-zero-twist.json")
    with pytest.raises(interlace.DesignError, match=r"did you mean 'II'\?"):
        interlace.solve(d, stages=("I", "ii"))
