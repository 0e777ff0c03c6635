"""The report, figures and cutting sheets of a run agree with result.json and the physics."""

from __future__ import annotations

import csv
import dataclasses
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import design, panel
from matplotlib.image import imread

import interlace
from interlace import fabrication, plots, report
from interlace.result import Result

SVG = "{http://www.w3.org/2000/svg}"
# Columns that hold names or words, not quantities: the only ones without a unit.
WORD_COLUMNS = {"Panel", "End", "Order", "Kind", "Stage", "IPOPT message", "Order holds", "#", "Value"}


def weave(edges: int = 20):
    """Four 8 m panels over 6 m on a 2 m grid, woven: each passes over one and under one."""
    return design(
        [
            panel("A1", 8.0, (-3, -1, 0), (3, -1, 0), edges, (10, 10)),
            panel("A2", 8.0, (-3, 1, 0), (3, 1, 0), edges, (-10, -10)),
            panel("B1", 8.0, (-1, -3, 0), (-1, 3, 0), edges, (10, 10)),
            panel("B2", 8.0, (1, -3, 0), (1, 3, 0), edges, (-10, -10)),
        ],
        [
            {"over": "A1", "under": "B1", "handle": [-1, -1, 2.0], "offset": 0.1},
            {"over": "B2", "under": "A1", "handle": [1, -1, 2.0], "offset": 0.1},
            {"over": "B1", "under": "A2", "handle": [-1, 1, 2.0], "offset": 0.1},
            {"over": "A2", "under": "B2", "handle": [1, 1, 2.0], "offset": 0.1},
        ],
        name="weave",
    )


@pytest.fixture(scope="module")
def result():
    # Rod stages only: the shell stage's report paths are tested with shell dicts below
    # and end to end in test_case_studies.
    return interlace.solve(weave(), shell="never")


@pytest.fixture(scope="module")
def out(result, tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    result.save(d)
    report.write_report(result, d)
    plots.write_figures(result, d / "figures")
    fabrication.write_fabrication(result, d / "fabrication")
    return d


@pytest.fixture(scope="module")
def saved(out):
    return json.loads((out / "result.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def rep(out):
    return json.loads((out / "report.json").read_text(encoding="utf-8"))


def with_shell(result: Result, shift: float, **keys) -> Result:
    """The result as if a shell stage had lifted every panel by ``shift`` (m)."""
    panels = [{"vertices": (p.vertices + [0.0, 0.0, shift]).tolist()} for p in result.final.panels]
    return dataclasses.replace(result, shell=dict(keys, panels=panels))


# -- report ------------------------------------------------------------------------------


def test_report_numbers_are_those_of_result_json(result, saved, rep):
    assert rep["final_stage"] == "III"
    final = saved["stages"]["III"]
    for k, row in enumerate(rep["panels"]):
        sp, sr = final["panels"][k], final["reactions"][k]
        assert row["name"] == sp["name"]
        assert row["apex_height"] == sp["apex_height"]
        assert row["max_stress"] == sp["max_stress"]
        assert row["energy"] == sp["energy"]
        for end in ("start", "end"):
            assert row["reactions"][end]["force"] == sr[end]["force"]
            assert row["reactions"][end]["moment"] == sr[end]["moment"]
            assert row["reactions"][end]["force_magnitude"] == pytest.approx(np.linalg.norm(sr[end]["force"]))
        assert row["length"] == saved["design"]["panels"][k]["length"]
    assert len(rep["overlaps"]) == 4
    for ro, so in zip(rep["overlaps"], final["overlaps"], strict=True):
        for key in ("over", "under", "offset", "distance", "clearance", "order_ok", "connector_force"):
            assert ro[key] == so[key]
    for name in ("I", "II", "III"):
        st, ss = rep["stages"][name], saved["stages"][name]
        assert st["ipopt"]["status"] == ss["ipopt"]["status"] == 0
        assert st["ipopt"] == ss["ipopt"]
        assert st["max_constraint_violation"] == ss["max_constraint_violation"]
        assert st["energy"] == ss["energy"]
        assert st["wall_seconds"] == saved["timings"][name]
    assert rep["timings"] == saved["timings"]
    assert rep["shell"] is None


def test_utilisation_is_stress_over_strength_from_the_physics(saved, rep):
    m = saved["design"]["material"]
    G = m["E"] / (2 * (1 + m["nu"]))
    for row, dp, sp in zip(
        rep["panels"], saved["design"]["panels"], saved["stages"]["III"]["panels"], strict=True
    ):
        kappa = np.abs(np.asarray(sp["curvature"]))  # (strong κ1, weak κ2) per interior vertex
        weak = m["E"] * dp["thickness"] * kappa[:, 1] / 2
        strong = m["E"] * dp["width"] * kappa[:, 0] / 2
        shear = G * dp["thickness"] * np.abs(sp["twist_rate"])
        assert row["utilisation"]["bending"] == pytest.approx((weak + strong).max() / m["f_m"], rel=1e-12)
        assert row["utilisation"]["torsion"] == pytest.approx(shear.max() / m["f_v"], rel=1e-12)
        assert row["max_stress"]["weak_axis_bending"] == pytest.approx(weak.max(), rel=1e-12)
        # The corner rule is between the larger stress alone and the sum of both maxima.
        assert max(weak.max(), strong.max()) <= row["utilisation"]["bending"] * m["f_m"] * (1 + 1e-12)
        assert row["utilisation"]["bending"] * m["f_m"] <= (weak.max() + strong.max()) * (1 + 1e-12)


def test_report_md_has_a_row_per_panel_and_units_in_headers(out, result):
    md = (out / "report.md").read_text(encoding="utf-8")
    panels_table = md.split("## Panels")[1].split("###")[0]
    for p in result.design.panels:
        assert sum(line.startswith(f"| {p.name} |") for line in panels_table.splitlines()) == 1
        assert sum(line.startswith(f"| {p.name} | start |") for line in md.splitlines()) == 1
    for o in result.design.overlaps:
        assert f"| {o.over} > {o.under} |" in md
    lines = md.splitlines()
    headers = [lines[i - 1] for i, line in enumerate(lines) if line.startswith("|---")]
    assert len(headers) >= 5
    for h in headers:
        for col in (c.strip() for c in h.strip("|").split(" | ")):
            assert col in WORD_COLUMNS or col.endswith(")"), f"column {col!r} has no unit"


def test_report_of_a_loaded_result_is_the_same(out, rep):
    again = report.build_report(Result.load(out))
    assert json.loads(json.dumps(again)) == rep


def test_report_writes_whatever_the_shell_stage_left(result, tmp_path):
    shelled = with_shell(
        result,
        0.03,
        intersections=0,
        steps=250,
        min_clearance=0.004,
        residual=0.002,
        static={"status": 0, "iterations": 12, "contact_pairs": 300, "seconds": 1.5},
        overlaps=[{"over": "A1", "under": "B1", "clearance": 0.07}, {"pair": [0, 2], "gap": 0.01}],
    )
    report.write_report(shelled, tmp_path)
    rep = json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))
    assert rep["shell"]["intersections"] == 0 and rep["shell"]["steps"] == 250
    assert rep["shell"]["overlaps"] == shelled.shell["overlaps"]
    assert "panels" not in rep["shell"]  # the vertices live in result.json
    assert [p["shell_max_displacement"] for p in rep["panels"]] == pytest.approx([0.03] * 4)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    shell_part = md.split("## Shell stage")[1]
    assert "| intersections (–) | 0 |" in shell_part
    assert "| min clearance (m) | 0.004 |" in shell_part
    assert "0.07" in shell_part
    assert "| residual (N) | 0.002 |" in shell_part
    assert "| static solve: iterations | 12 |" in shell_part
    assert "| static solve: seconds (s) | 1.5 |" in shell_part
    # A list where a count was expected is counted; keys may be missing altogether.
    report.write_report(with_shell(result, 0.0, intersections=[[0, 1]]), tmp_path / "list")
    assert "| intersections (count) | 1 |" in (tmp_path / "list" / "report.md").read_text(encoding="utf-8")
    report.write_report(dataclasses.replace(result, shell={}), tmp_path / "empty")
    assert "## Shell stage" in (tmp_path / "empty" / "report.md").read_text(encoding="utf-8")


@pytest.mark.parametrize(("ratio", "warned"), [(1.23, False), (2.5, True), (None, False)])
def test_a_shell_state_far_beyond_the_rod_shape_is_warned_of(result, tmp_path, ratio, warned):
    """Where the shell stage's state stores more than SHELL_STRAIN_WARNING x the plate
    energy of the Stage III shape (the star of six chords: 9.2x), the report, the CLI and
    the viewer say that the rod stage's stresses understate the final geometry's; at the
    trefoil's 1.23x they do not."""
    energy = {"bend": 2.0 * (ratio or 1.0), "membrane": 0.1, "gauss": -0.1, "contact": 0.0, "coupling": 0.0}
    shelled = with_shell(
        result, 0.01, ran=True, energy=dict(energy, total=sum(energy.values())), plate_reference=2.0,
        shell_to_plate_reference=ratio,
    )
    lines = shelled.shell_warnings()
    assert len(lines) == int(warned)
    report.write_report(shelled, tmp_path)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert ("**Warning:** the shell stage's final state stores" in md) == warned
    assert json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))["warnings"] == lines
    if warned:
        assert f"{ratio:.1f}x the plate energy" in lines[0] and "understate" in lines[0]


# -- figures -----------------------------------------------------------------------------


def test_figures_are_valid_images_of_a_sane_size(out):
    names = {"diagram", "stage_I", "stage_II", "stage_III", "final", "utilisation"}
    panels = {f"panel_{n}" for n in ("A1", "A2", "B1", "B2")}
    assert {p.stem for p in (out / "figures").glob("*.png")} == names | panels
    for name in panels:
        assert imread(out / "figures" / f"{name}.png")[..., :3].std() > 0.02
    sizes = {}
    for name in names:
        img = imread(out / "figures" / f"{name}.png")
        assert img.ndim == 3 and img.shape[2] in (3, 4)
        assert 500 <= img.shape[0] <= 3000 and 500 <= img.shape[1] <= 3000
        assert img[..., :3].std() > 0.02, f"{name}.png is blank"
        sizes[name] = img.shape
    # One camera: the stage renders can be flipped through.
    assert len({sizes[n] for n in names - {"diagram"}}) == 1


def test_diagram_numbers_each_panel_at_both_ends_and_labels_each_crossing(result):
    fig = plots.diagram(result)
    texts = [t.get_text() for t in fig.axes[0].texts]
    for k in range(len(result.design.panels)):
        assert texts.count(str(k + 1)) == 2
    for o in result.design.overlaps:
        assert texts.count(f"{o.over} > {o.under}") == 1


def test_figures_of_one_stage_and_of_a_shell_run(result, tmp_path):
    one = interlace.solve(weave(), stages=("I",))
    plots.write_figures(one, tmp_path / "one")
    assert {p.stem for p in (tmp_path / "one").glob("*.png")} == {
        "diagram",
        "stage_I",
        "final",
        "utilisation",
        *(f"panel_{p.name}" for p in one.design.panels),
    }
    shelled = interlace.solve(weave(), shell="always")
    plots.write_figures(shelled, tmp_path / "shell")
    scene, caption = plots.final_scene(shelled)
    assert caption == "after the shell stage"
    # the final render draws the shell stage's own meshes
    assert len(scene[0][2]) == sum(k == 0 for k in shelled.shell["mesh"]["triangle_panels"])
    assert (
        imread(tmp_path / "shell" / "final.png").shape == imread(tmp_path / "shell" / "stage_III.png").shape
    )


def test_panel_figure_plots_the_stage_stresses_against_arc_length(result):
    fig = plots.panel_figure(result, 2)
    panel, state = result.design.panels[2], result.final.panels[2]
    s = state.stresses(panel)
    curvature, moment, sigma, tau = fig.axes
    arc = np.arange(1, panel.edges) * panel.edge_length
    assert np.allclose(sigma.lines[2].get_xdata(), arc)
    assert np.allclose(sigma.lines[2].get_ydata(), (s["weak_axis_bending"] + s["strong_axis_bending"]) / 1e6)
    assert np.allclose(tau.lines[0].get_ydata(), s["torsional_shear"] / 1e6)
    assert np.allclose(curvature.lines[0].get_ydata(), state.curvature[:, 1])
    E, w, t = panel.material.E, panel.width, panel.thickness
    assert np.allclose(
        moment.lines[0].get_ydata(), E * w * t**3 / 12 * state.curvature[:, 1] / 1e3, rtol=1e-9
    )
    # the strengths are drawn as the thresholds
    assert sigma.lines[3].get_ydata()[0] == pytest.approx(panel.material.f_m / 1e6)
    assert tau.lines[1].get_ydata()[0] == pytest.approx(panel.material.f_v / 1e6)
    # a dotted line at each connector, across the whole height of every axes
    expected = sorted(s for _, s in coupled_positions(result.to_dict(), panel.name))
    for ax in fig.axes:
        (dots,) = ax.collections
        segments = dots.get_segments()
        assert sorted(float(seg[0, 0]) for seg in segments) == pytest.approx(expected)
        assert all(seg[0, 0] == seg[1, 0] and (seg[0, 1], seg[1, 1]) == (0.0, 1.0) for seg in segments)
        assert dots.get_transform() == ax.get_xaxis_transform()  # y from the axes' bottom to top
        assert dots.get_linestyle()[0][1] is not None  # dotted


@pytest.mark.parametrize("vmax", [2.0, 2.3354025062365684, 6.16])
def test_utilisation_ticks_stay_on_the_scale(vmax):
    ticks = plots.utilisation_ticks(vmax)
    assert ticks[0] == 0.0 and 1.0 in ticks and ticks[-1] == vmax
    assert all(0.0 <= t <= vmax for t in ticks) and ticks == sorted(ticks)


def test_utilisation_figure_diverges_at_one_and_warns_when_the_shell_moved_far(result):
    scene, caption = plots.final_scene(result)
    fig = plots.utilisation_figure(result, scene, plots._limits([scene]), caption)
    bar = fig.axes[-1]
    # 1.0 sits halfway up the colour bar whatever the peak, and is marked by a line.
    mid = bar.transAxes.inverted().transform(bar.transData.transform((0.0, 1.0)))[1]
    assert mid == pytest.approx(0.5, abs=1e-6)
    assert bar.get_ylim()[0] == 0.0 and bar.get_ylim()[1] >= 2.0
    assert any(np.allclose(ln.get_ydata(), 1.0) for ln in bar.lines)
    assert [a.get_title() for a in fig.axes[1:3]] == ["plan", "elevation, looking along +y"]
    texts = " ".join(t.get_text() for t in fig.texts)
    assert "warning" not in texts
    for shift, warned in ((0.2, True), (0.01, False)):
        moved = with_shell(result, shift)
        scene, caption = plots.final_scene(moved)
        fig = plots.utilisation_figure(moved, scene, plots._limits([scene]), caption)
        texts = " ".join(t.get_text() for t in fig.texts)
        assert ("warning: the shell stage moved A1, A2, B1, B2 by more than 0.05 m" in texts) is warned


# -- fabrication -------------------------------------------------------------------------


def coupled_positions(saved, name: str) -> list[tuple[str, float]]:
    """(id, s) of every stage III coupling on a panel, from result.json alone."""
    dp = next(p for p in saved["design"]["panels"] if p["name"] == name)
    out = []
    for j, o in enumerate(saved["stages"]["III"]["overlaps"]):
        for role in ("over", "under"):
            if o[role] == name:
                # the coupled point (edge, s): arc length (edge + s) × edge length
                out.append((f"connector-{j}-{role}", sum(o[f"{role}_point"]) * dp["length"] / dp["edges"]))
    return sorted(out, key=lambda t: t[1])


def test_svg_outline_is_the_panel_to_scale_with_its_connectors(out, saved):
    mm = 1000.0 / fabrication.SCALE  # sheet mm per metre of timber
    for dp in saved["design"]["panels"]:
        root = ET.parse(out / "fabrication" / f"{dp['name']}.svg").getroot()
        assert root.tag == f"{SVG}svg"
        _, _, w, h = map(float, root.get("viewBox").split())
        assert root.get("width") == f"{w:g}mm" and root.get("height") == f"{h:g}mm"
        outline = root.find(f".//{SVG}rect[@id='outline']")
        x0 = float(outline.get("x"))
        assert float(outline.get("width")) == pytest.approx(dp["length"] * mm, abs=1e-3)
        assert float(outline.get("height")) == pytest.approx(dp["width"] * mm, abs=1e-3)
        assert x0 + float(outline.get("width")) <= w
        supports = sorted(
            float(e.get("x1")) - x0 for e in root.iter(f"{SVG}line") if e.get("class") == "support"
        )
        assert supports == pytest.approx([0.0, dp["length"] * mm], abs=1e-3)
        ticks = {
            e.get("id"): float(e.get("x1")) - x0
            for e in root.iter(f"{SVG}line")
            if e.get("class") == "connector"
        }
        expected = coupled_positions(saved, dp["name"])
        assert len(expected) == 2  # every panel of the weave passes over one and under one
        assert sorted(ticks) == sorted(i for i, _ in expected)
        for tick, s in expected:
            assert ticks[tick] == pytest.approx(s * mm, abs=1e-3)
        assert f"cut length {dp['length']:.3f} m" in "".join(root.itertext())


def test_cut_list_has_a_row_per_connector_with_lengths_and_positions(out, saved, result):
    with open(out / "fabrication" / "cut_list.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == fabrication.CUT_LIST_COLUMNS
    # Every panel of the weave has two connectors: two rows each, in design order.
    assert [r["panel"] for r in rows] == [p.name for p in result.design.panels for _ in range(2)]
    for p in result.design.panels:
        mine = [r for r in rows if r["panel"] == p.name]
        for r in mine:
            assert float(r["length_m"]) == p.length
            assert float(r["width_m"]) == p.width and float(r["thickness_m"]) == p.thickness
            volume = p.length * p.width * p.thickness
            assert float(r["volume_m3"]) == pytest.approx(volume, rel=1e-5)
            assert float(r["mass_kg"]) == pytest.approx(volume * p.material.rho, rel=1e-3)
            assert (out / "fabrication" / r["sheet"]).is_file() and (out / "fabrication" / r["dxf"]).is_file()
            assert float(r["hole_diameter_m"]) == fabrication.HOLE_DIAMETER
        got = [(f"connector-{r['overlap']}-{r['role']}", float(r["s_m"])) for r in mine]
        expected = coupled_positions(saved, p.name)
        assert [i for i, _ in got] == [i for i, _ in expected]
        assert [s for _, s in got] == pytest.approx([s for _, s in expected], abs=5e-7)


def test_a_panel_without_connectors_has_one_row(result):
    bare = dataclasses.replace(result, stages={k: v for k, v in result.stages.items() if k != "III"})
    rows = list(csv.DictReader(fabrication.cut_list(bare).splitlines()))
    assert [r["panel"] for r in rows] == [p.name for p in result.design.panels]
    assert all(r["overlap"] == "" and r["s_m"] == "" for r in rows)


def test_sheet_names_are_safe_and_unique():
    d = design([panel("a/b", 8.0, (0, 0, 0), (6, 0, 0)), panel("a_b", 8.0, (0, 2, 0), (6, 2, 0))])
    names = fabrication.sheet_names(Result(design=d, stages={}))
    assert names == {"a/b": "a_b", "a_b": "a_b_"}


def test_json_files_are_json_modules_own_text_byte_for_byte(result, out):
    # result.json and report.json come from a faster encoder of their own
    # (result.indented): the same bytes json.dumps(json_safe(x), indent=1) writes, on a
    # run's documents and on everything such a document can hold.
    import enum

    from interlace.result import indented, json_safe

    class Level(enum.IntEnum):
        HIGH = 3

    class Text(str):
        pass

    odd = {
        "empty": [[], {}, [[]], [{}]],
        "numbers": [1, 2.5, -0.0, 1e300, 5e-324, float("nan"), float("inf"), -float("inf"), 10**30, -5],
        "rows": [[1.0, 2.0], [3.0, float("nan")]],
        "rows, mixed": [[1.0, 2], [3, 4.0], [5.0]],
        'é"\\\n\t\x01 €': 'ü € \u2028 "q"',
        "tuples": (1, (2.0, 3)),
        "numpy": [np.float64(1.5), np.float32(0.1), np.int64(7), np.bool_(True), np.arange(3)],
        "arrays": [np.array([[1.5, np.nan], [2.0, 3.0]]), np.array([], float), np.float32("inf")],
        "words": [True, False, None, "a", 1, 2.0, Level.HIGH, Text("sub")],
    }
    for doc in (odd, result.to_dict(), report.build_report(result)):
        for ascii_only in (True, False):
            want = json.dumps(json_safe(doc), indent=1, ensure_ascii=ascii_only, allow_nan=False)
            assert indented(doc, ascii_only) == want
    assert (out / "result.json").read_text(encoding="utf-8") == json.dumps(json_safe(result.to_dict()), indent=1)
    rep = report.build_report(result)
    assert (out / "report.json").read_text(encoding="utf-8") == json.dumps(
        json_safe(rep), indent=1, ensure_ascii=False, allow_nan=False
    )
    assert indented({1: "a"}) is None  # a key that is no string: left to json
    with pytest.raises(TypeError, match="not JSON serializable"):
        indented({"a": object()})


def test_markdown_numbers_have_no_negative_zero_and_points_no_s_of_one():
    # The shell table printed "coupling (J) | -0"; a handle at a vertex read "11 + 1.000".
    assert report._num(-0.0) == report._num(0.0) == "0"
    assert report._num(-1.5e-7) == "-1.500e-07" and report._num(2.5) == "2.5"
    assert report._point({"over_point": [11, 0.99999999]}, "over") == "12 + 0.000"
    assert report._point({"over_point": [11, 0.25]}, "over") == "11 + 0.250"
    assert report._point({"under_point": [0, 0.0]}, "under") == "0 + 0.000"


def test_the_energy_table_adds_up_to_the_stage_energy(out, saved):
    # A panel's energy leaves out its clamped ends' half cells (the shape between its end
    # vertices); the table's panel rows summed to 0.6-6 % less than the stage's energy
    # with no row saying where the rest was.
    md = (out / "report.md").read_text(encoding="utf-8")
    table = md.split("### Elastic energy", 1)[1].split("\n\n", 2)[1].splitlines()
    head = [c.strip() for c in table[0].strip("|").split("|")]
    rows = {r.strip("|").split("|")[0].strip(): [float(c) for c in r.strip("|").split("|")[1:]] for r in table[2:]}
    stage = saved["stages"]["III"]
    panels = [p["name"] for p in stage["panels"]]
    assert list(rows) == [*panels, "support clamps", "stage III"]
    for i, term in enumerate(h.removesuffix(" (J)") for h in head[1:]):
        assert rows["stage III"][i] == pytest.approx(stage["energy"][term], rel=1e-3)
        assert sum(rows[n][i] for n in [*panels, "support clamps"]) == pytest.approx(
            stage["energy"][term], rel=2e-3, abs=1e-3
        )
    assert rows["support clamps"][head.index("total (J)") - 1] > 0  # twisted ends store energy there


@pytest.mark.parametrize(("thickness", "gravity", "hangs"), [(0.005, True, True), (0.008, True, False), (0.005, False, False)])
def test_a_panel_that_hangs_below_its_supports_is_warned_of(tmp_path, thickness, gravity, hangs):
    """A 10 m panel over 6 m (0.24 m wide timber) with gravity hangs 3.55 m below its
    supports at 5 mm thick and stands 3.38 m high at 8 mm: the arch a designer of actively
    bent panels means is not there, so the run says so; without gravity it arches."""
    d = dataclasses.replace(
        interlace.design.from_dict(
            {"name": "sag", "panels": [{"name": "P", "length": 10, "width": 0.24, "thickness": thickness,
                                        "start": [0, 0, 0.5], "end": [6, 0, 0.5], "edges": 30}]}
        ),
        gravity=gravity,
    )
    res = interlace.solve(d, shell="never")  # a hanging panel may pass through itself
    lines = res.sag_warnings()
    assert len(lines) == int(hangs), lines
    if hangs:
        assert "panel 'P' reaches" in lines[0] and "below its lower support" in lines[0] and "weight" in lines[0]
        low = 0.5 - float(res.final.panels[0].vertices[:, 2].min())
        assert f"{low:.3g} m below" in lines[0]
        report.write_report(res, tmp_path)
        assert "**Warning:** stage III: panel 'P' reaches" in (tmp_path / "report.md").read_text(encoding="utf-8")
