"""The engineer's report of a run: ``report.json`` and the same numbers as ``report.md``.

Everything is read from :meth:`Result.to_dict` (the very dict ``result.json`` is made
of), so a number in the report is the number in ``result.json``; only utilisations,
magnitudes and shell displacements are derived here. Nothing is re-solved.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .design import Panel
from .result import PanelState, Result, indented, json_safe, write_atomic

STAGE_TITLES = {"I": "planar elastica", "II": "twisted elastica", "III": "interlaced"}

UTILISATION_RULE = {
    "bending": "max over the panel's interior vertices of (σ_weak + σ_strong) / f_m: the two "
    "extreme-fibre bending stresses of a section add up at a corner of the rectangle; this is "
    "EN 1995-1-1 eq. 6.11 with k_m = 1 instead of 0.7 (conservative) and without axial stress; "
    "against the characteristic strength f_m as given (no k_mod, no γ_M)",
    "torsion": "max over the panel's interior vertices of τ_tor / f_v, with k_shape = 1 "
    "(EN 1995-1-1 eq. 6.14 allows up to 2; conservative), against the characteristic f_v as given",
}


def _point(o: dict[str, Any], role: str) -> str:
    """A coupled point as "edge + s" (s along the edge); a result written
    before the points has only the vertex."""
    if f"{role}_point" in o:
        e, t = int(o[f"{role}_point"][0]), float(o[f"{role}_point"][1])
        if round(t, 3) >= 1.0:  # the next edge's start: "12 + 0.000", not "11 + 1.000"
            e, t = e + 1, t - 1.0
        return f"{e} + {max(t, 0.0):.3f}"
    return str(o[f"{role}_vertex"])


def bending_utilisation(state: PanelState, panel: Panel) -> np.ndarray:
    """(σ_weak + σ_strong) / f_m at each interior vertex (–); see ``UTILISATION_RULE``."""
    s = state.stresses(panel)
    return np.asarray((s["weak_axis_bending"] + s["strong_axis_bending"]) / panel.material.f_m, dtype=float)


def torsion_utilisation(state: PanelState, panel: Panel) -> np.ndarray:
    """τ_tor / f_v at each interior vertex (–)."""
    return state.stresses(panel)["torsional_shear"] / panel.material.f_v


def _end(reaction: dict[str, list[float]]) -> dict[str, Any]:
    return dict(
        reaction,
        force_magnitude=float(np.linalg.norm(reaction["force"])),
        moment_magnitude=float(np.linalg.norm(reaction["moment"])),
    )


def _panel_row(
    panel: Panel, state: PanelState, saved: dict[str, Any], reaction: dict[str, Any]
) -> dict[str, Any]:
    ub, ut = bending_utilisation(state, panel), torsion_utilisation(state, panel)
    return {
        "name": panel.name,
        "length": panel.length,
        "width": panel.width,
        "thickness": panel.thickness,
        "span": panel.span,
        "apex_height": saved["apex_height"],
        "max_stress": saved["max_stress"],
        "f_m": panel.material.f_m,
        "f_v": panel.material.f_v,
        "utilisation": {
            "bending": float(ub.max(initial=0.0)),
            "torsion": float(ut.max(initial=0.0)),
            # Interior vertex k is centreline vertex k + 1.
            "bending_vertex": int(np.argmax(ub)) + 1,
        },
        "energy": saved["energy"],
        "reactions": {"start": _end(reaction["start"]), "end": _end(reaction["end"])},
    }


def shell_displacements(result: Result) -> list[float] | None:
    """Per panel, how far (m) the shell stage moved the centreline from the last rod stage
    (compared at equal arc-length fractions), or None when the shell did not run."""
    if not result.shell or "panels" not in result.shell:
        return None
    rods, finals = [p.vertices for p in result.final.panels], result.final_vertices()
    return [
        float(np.linalg.norm(f - _resample(r, len(f)), axis=1).max())
        for r, f in zip(rods, finals, strict=True)
    ]


def _resample(poly: np.ndarray, count: int) -> np.ndarray:
    """``count`` points at equal arc-length fractions along a polyline."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(t, s, poly[:, i]) for i in range(3)], axis=1)


def build_report(result: Result, saved: dict[str, Any] | None = None) -> dict[str, Any]:
    """The report as a JSON-ready dict (what ``report.json`` holds); ``saved``:
    ``result.to_dict()``, if already made."""
    saved = saved if saved is not None else result.to_dict()
    design = result.design
    stages: dict[str, Any] = {}
    for name, st in result.stages.items():
        sd = saved["stages"][name]
        stages[name] = {
            "title": STAGE_TITLES.get(name, name),
            "ipopt": sd["ipopt"],
            "max_constraint_violation": sd["max_constraint_violation"],
            "energy": sd["energy"],
            "wall_seconds": result.timings.get(name),
            "panels": [
                _panel_row(p, s, sp, r)
                for p, s, sp, r in zip(design.panels, st.panels, sd["panels"], sd["reactions"], strict=True)
            ],
        }
    final = result.final.name
    panels = stages[final]["panels"]
    moved = shell_displacements(result)
    if moved is not None:
        for row, d in zip(panels, moved, strict=True):
            row["shell_max_displacement"] = d
    shell = None
    if result.shell is not None:
        # The shell's vertices are in result.json and the meshes; the report keeps its numbers.
        shell = {k: v for k, v in saved["stages"]["shell"].items() if k != "panels"}
        if "shell" in result.timings:
            shell["wall_seconds"] = result.timings["shell"]
    return {
        "design": {"name": design.name, "description": design.description, "gravity": design.gravity},
        "interlace_version": saved["interlace_version"],
        "units": dict(saved["units"], utilisation="1", moment="N·m", time="s"),
        "utilisation_rule": UTILISATION_RULE,
        "final_stage": final,
        "panels": panels,
        "overlaps": saved["stages"]["III"]["overlaps"] if "III" in saved["stages"] else [],
        "stages": stages,
        "shell": shell,
        "timings": saved["timings"],
        "warnings": result.warnings(),  # what the CLI warns of
    }


# -- markdown ---------------------------------------------------------------------------


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "**NO**"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        if x == 0:
            return "0"  # also -0.0, which printed as "-0"
        return f"{x:.{digits}g}" if 1e-3 <= abs(x) < 1e6 else f"{x:.{digits - 1}e}"
    return str(x)


def _util(u: float) -> str:
    return f"**{u:.3f}** ✗" if u > 1 else f"{u:.3f}"


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + "|".join("---" for _ in header) + "|"]
    out += [line([c if isinstance(c, str) else _num(c) for c in row]) for row in rows]
    return out + [""]


_SHELL_UNITS = {
    "seconds": "s",
    "wall_seconds": "s",
    "steps": "–",
    "intersections": "–",
    "initial_intersections": "–",
    "rod_energy": "J",
    "plate_reference": "J",
    "rod_to_shell": "–",
    "shell_to_plate_reference": "–",
}


def _shell_unit(key: str) -> str:
    if key in _SHELL_UNITS:
        return _SHELL_UNITS[key]
    for word, unit in (
        ("clearance", "m"),
        ("distance", "m"),
        ("gap", "m"),
        ("force", "N"),
        ("residual", "N"),
    ):
        if word in key:
            return unit
    return ""


def _label(key: str) -> str:
    unit = _shell_unit(key)
    return f"{key.replace('_', ' ')} ({unit})" if unit else key.replace("_", " ")


def _scalar(v: Any) -> bool:
    return isinstance(v, (int, float, str, bool)) or v is None


def render_markdown(rep: dict[str, Any]) -> str:
    """``report.md`` from :func:`build_report`'s dict (so the two cannot disagree)."""
    d = rep["design"]
    final = rep["final_stage"]
    lines = [f"# {d['name'] or 'interlace design'} — form-finding report", ""]
    if d["description"]:
        lines += [d["description"], ""]
    lines += [
        f"interlace {rep['interlace_version']}. SI units; stresses in MPa here, in Pa in "
        f"`report.json`. Gravity {'on' if d['gravity'] else 'off'}. Panel values are from the "
        f"last rod stage ({final}, {rep['stages'][final]['title']}).",
        "",
        "## Panels",
        "",
    ]
    panels = rep["panels"]
    rows = []
    for p in panels:
        s, u = p["max_stress"], p["utilisation"]
        rows.append(
            [p["name"], p["length"], p["span"], p["width"], p["thickness"], p["apex_height"]]
            + [s["weak_axis_bending"] / 1e6, s["strong_axis_bending"] / 1e6, s["torsional_shear"] / 1e6]
            + [p["f_m"] / 1e6, _util(u["bending"]), p["f_v"] / 1e6, _util(u["torsion"])]
        )
    lines += _table(
        ["Panel", "Length (m)", "Span (m)", "Width (m)", "Thickness (m)", "Apex height (m)"]
        + ["σ weak max (MPa)", "σ strong max (MPa)", "τ torsion max (MPa)"]
        + ["f_m (MPa)", "Bending utilisation (–)", "f_v (MPa)", "Torsion utilisation (–)"],
        rows,
    )
    lines += [
        "Apex height: above the lower support. Utilisation rules — bending: "
        f"{rep['utilisation_rule']['bending']}; torsion: {rep['utilisation_rule']['torsion']}. "
        "✗ marks a utilisation above 1.",
        "",
    ]
    if any("shell_max_displacement" in p for p in panels):
        lines += [
            "The shell stage moved the centrelines by at most "
            + ", ".join(f"{p['name']} {p['shell_max_displacement']:.3g} m" for p in panels)
            + " from these rod shapes.",
            "",
        ]
    lines += [line for w in rep.get("warnings", []) for line in (f"**Warning:** {w}.", "")]
    terms = list(dict.fromkeys([*(k for p in panels for k in p["energy"] if k != "total"), "total"]))
    lines += ["### Elastic energy", ""]
    # A panel's row is the energy of its shape between its end vertices; the clamps hold
    # the rest, at the supports' half cells (up to 6 % of a stage's energy with twisted
    # ends): shown, so that the column sums are the stage's energies.
    whole = rep["stages"][final]["energy"]
    clamps = [whole.get(t, 0.0) - sum(p["energy"].get(t, 0.0) for p in panels) for t in terms]
    lines += _table(
        ["Panel"] + [f"{t} (J)" for t in terms],
        [[p["name"]] + [p["energy"].get(t) for t in terms] for p in panels]
        + [["support clamps"] + [c if abs(c) > 1e-9 * max(abs(whole.get("total", 0.0)), 1e-300) else 0.0 for c in clamps]]
        + [[f"stage {final}"] + [whole.get(t) for t in terms]],
    )
    lines += [
        "A panel's energy is that of its shape between its two end vertices; the support "
        f"clamps' row is the rest of stage {final}'s energy, stored where each clamped end "
        "meets its support's frame.",
        "",
    ]
    lines += ["### Support reactions", "", "Force and moment the support exerts on the panel.", ""]
    rows = []
    for p in panels:
        for end in ("start", "end"):
            r = p["reactions"][end]
            rows.append(
                [p["name"], end, *r["force"], r["force_magnitude"], *r["moment"], r["moment_magnitude"]]
            )
    lines += _table(
        ["Panel", "End", "Fx (N)", "Fy (N)", "Fz (N)", "|F| (N)"]
        + ["Mx (N·m)", "My (N·m)", "Mz (N·m)", "|M| (N·m)"],
        rows,
    )
    if rep["overlaps"]:
        lines += ["## Overlaps (stage III)", ""]
        rows = []
        for j, o in enumerate(rep["overlaps"]):
            order = "n/a (proximity)" if o["kind"] == "proximity" else o["order_ok"]
            f = o["connector_force"]
            m = o.get("connector_moment", [float("nan")] * 3)  # absent in older results
            rows.append(
                [j, f"{o['over']} > {o['under']}", o["kind"], _point(o, "over"), _point(o, "under")]
                + [o["offset"], o["distance"], o["clearance"], order, *f, float(np.linalg.norm(f))]
                + [float(np.linalg.norm(m))]
            )
        lines += _table(
            ["#", "Order", "Kind", "Over point (edge + s)", "Under point (edge + s)", "Offset asked (m)"]
            + ["Distance reached (m)", "Clearance (m)", "Order holds"]
            + ["Connector Fx (N)", "Connector Fy (N)", "Connector Fz (N)", "Connector |F| (N)"]
            + ["Connector |M| (N·m)"],
            rows,
        )
        lines += [
            "Clearance: distance between the coupled centreline vertices minus half of each "
            "thickness. Connector force: the net force the connector exerts on the over panel "
            "(the under panel gets the opposite), from all of the coupling's terms; |M|: its "
            "moment about the over point (stacked couplings turn with the over panel's normal).",
            "",
        ]
    lines += ["## Solver", ""]
    rows = []
    for name, st in rep["stages"].items():
        ip = st["ipopt"]
        rows.append(
            [f"{name} ({st['title']})", ip.get("status"), ip.get("message", ""), ip.get("iterations")]
            + [ip.get("seconds"), st["wall_seconds"], st["max_constraint_violation"], st["energy"]["total"]]
        )
    lines += _table(
        ["Stage", "IPOPT status (–)", "IPOPT message", "Iterations (–)", "IPOPT time (s)"]
        + ["Wall time (s)", "Max constraint violation (m or rad)", "Total energy (J)"],
        rows,
    )
    if "total" in rep["timings"]:
        lines += [f"Total wall time: {rep['timings']['total']:.3g} s.", ""]
    lines += _shell_markdown(rep["shell"])
    return "\n".join(lines)


def _shell_markdown(shell: dict[str, Any] | None) -> list[str]:
    lines = ["## Shell stage", ""]
    if shell is None:
        return lines + ["Not run: the rod stages' result is final.", ""]
    rows = [[_label(k), v] for k, v in shell.items() if _scalar(v)]
    # The static solve's IPOPT status, iterations, contact pairs, ...
    static = shell.get("static")
    if isinstance(static, dict):
        rows += [[f"static solve: {_label(k)}", v] for k, v in static.items() if _scalar(v)]
    # The shell's energies (bend, membrane, gauss, contact, coupling, total).
    energy = shell.get("energy")
    if isinstance(energy, dict):
        rows += [[f"shell energy: {k} (J)", v] for k, v in energy.items() if _scalar(v)]
    # A list the shell may give instead of a count (e.g. the intersecting pairs) shows as one.
    rows += [
        [f"{k.replace('_', ' ')} (count)", len(v)]
        for k, v in shell.items()
        if isinstance(v, list) and k != "overlaps"
    ]
    if rows:
        lines += _table(["Quantity (unit)", "Value"], rows)
    overlaps = [o for o in shell.get("overlaps") or [] if isinstance(o, dict)]
    if overlaps:
        keys = list(dict.fromkeys(k for o in overlaps for k, v in o.items() if _scalar(v)))
        lines += ["### Overlaps after the shell stage", ""]
        lines += _table(
            ["#"] + [_label(k) for k in keys],
            [[j] + [o.get(k) for k in keys] for j, o in enumerate(overlaps)],
        )
    return lines


def write_report(result: Result, directory: Path, saved: dict[str, Any] | None = None) -> None:
    """Writes ``report.json`` and ``report.md`` into ``directory``; ``saved``:
    ``result.to_dict()``, if already made."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    rep = build_report(result, saved)
    text = indented(rep, ensure_ascii=False)  # json.dumps(json_safe(rep), indent=1, ...), faster
    if text is None:  # a key that is no string
        text = json.dumps(json_safe(rep), indent=1, ensure_ascii=False, allow_nan=False)
    write_atomic(directory / "report.json", text)
    write_atomic(directory / "report.md", render_markdown(rep))
