"""The result model: per-stage geometry, energies, stresses, reactions, clearances.

Everything here is derived from the solved state; nothing is re-solved. ``result.json``
is :meth:`Result.to_dict`; :meth:`Result.load` reads it back (for ``interlace report``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any, cast

import numpy as np

from ._version import package_version
from .design import Design, Panel, read_text_bounded
from .design import from_dict as design_from_dict
from .errors import DesignError, short

# Largest result.json `interlace report` reads (the pentafoil's is ~20 MB).
MAX_RESULT_BYTES = 1_000_000_000

STAGES = ("I", "II", "III")
# Largest |ΣF| on a panel, as a fraction of its largest support reaction, that counts
# as balanced (solver tolerance, with room).
BALANCE_TOLERANCE = 1e-3
# The shell stage's elastic energy at rest over the plate energy of the Stage III shape
# (stages.shell.shell_to_plate_reference) above which the run warns that parting the
# panels strained them well beyond the rod's shape. The case studies rest at 0.94-1.23
# of it, their near variants at up to 1.5; the star of six chords (tests/woven.py) at 9.2.
SHELL_STRAIN_WARNING = 2.0
# How far below its lower support, as a fraction of its span, a panel's centreline may
# reach before the run warns that it hangs instead of arching up. Actively bent arches
# stay above their supports; a 10 m panel over 6 m with gravity hangs 3.55 m below them
# at 5 mm thick and stands 3.38 m high at 8 mm (0.24 m wide timber).
SAG_WARNING = 0.05


@dataclass
class PanelState:
    """One panel at the end of a stage."""

    name: str
    vertices: np.ndarray  # (n+1, 3) m
    theta: np.ndarray  # (n,) rad
    m1: np.ndarray  # (n, 3) width direction
    m2: np.ndarray  # (n, 3) panel normal
    curvature: np.ndarray  # (n-1, 2) per unit length (1/m): (strong axis κ1, weak axis κ2)
    twist_rate: np.ndarray  # (n-1,) rad/m
    energy: dict[str, float]

    def stresses(self, panel: Panel) -> dict[str, np.ndarray]:
        """Extreme-fibre stresses per interior vertex (Pa)."""
        m = panel.material
        return {
            "weak_axis_bending": m.E * panel.thickness * np.abs(self.curvature[:, 1]) / 2,
            "strong_axis_bending": m.E * panel.width * np.abs(self.curvature[:, 0]) / 2,
            "torsional_shear": m.G * panel.thickness * np.abs(self.twist_rate),
        }

    def to_dict(self, panel: Panel | None = None) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name,
            "vertices": self.vertices.tolist(),
            "theta": self.theta.tolist(),
            "m1": self.m1.tolist(),
            "m2": self.m2.tolist(),
            "curvature": self.curvature.tolist(),
            "twist_rate": self.twist_rate.tolist(),
            "energy": self.energy,
        }
        if panel is not None:
            s = self.stresses(panel)
            d["max_stress"] = {k: float(v.max(initial=0.0)) for k, v in s.items()}
            d["apex_height"] = float(self.vertices[:, 2].max() - min(panel.start[2], panel.end[2]))
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PanelState:
        return cls(
            name=d["name"],
            vertices=np.asarray(d["vertices"], dtype=float),
            theta=np.asarray(d["theta"], dtype=float),
            m1=np.asarray(d["m1"], dtype=float),
            m2=np.asarray(d["m2"], dtype=float),
            curvature=np.asarray(d["curvature"], dtype=float).reshape(-1, 2),
            twist_rate=np.asarray(d["twist_rate"], dtype=float),
            energy=dict(d["energy"]),
        )


# The vector entries of a Stage III overlap report (numpy (3,) in a StageResult).
_OVERLAP_VECTORS = ("connector_force", "connector_moment", "connector_force_under", "connector_moment_under")


def _listed(x: Any) -> Any:
    """``x`` with numpy arrays as lists, through dicts and lists (for result.json)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, dict):
        return {k: _listed(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_listed(v) for v in x]
    return x


@dataclass
class StageResult:
    """One rod stage: per-panel states, energies, and (numpy (3,) vectors, N and N·m)
    each panel's support reactions and, in Stage III, each overlap's connector forces."""

    name: str
    panels: list[PanelState]
    energy: dict[str, float]
    max_constraint_violation: float
    ipopt: dict[str, Any]
    # per panel: start/end → force, moment (numpy (3,) once constructed; lists accepted)
    reactions: list[dict[str, dict[str, Any]]]
    overlaps: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.reactions = [
            {end: {k: np.asarray(v, dtype=float) for k, v in wrench.items()} for end, wrench in r.items()}
            for r in self.reactions
        ]
        self.overlaps = [
            {k: np.asarray(v, dtype=float) if k in _OVERLAP_VECTORS else v for k, v in o.items()}
            for o in self.overlaps
        ]

    def to_dict(self, design: Design | None = None) -> dict[str, Any]:
        return {
            "panels": [p.to_dict(design.panels[k] if design else None) for k, p in enumerate(self.panels)],
            "energy": self.energy,
            "max_constraint_violation": self.max_constraint_violation,
            "ipopt": self.ipopt,
            "reactions": _listed(self.reactions),
            "overlaps": _listed(self.overlaps),
        }

    @classmethod
    def from_dict(cls, name: str, d: dict[str, Any]) -> StageResult:
        return cls(
            name=name,
            panels=[PanelState.from_dict(p) for p in d["panels"]],
            energy=dict(d["energy"]),
            max_constraint_violation=float(d["max_constraint_violation"]),
            ipopt=dict(d["ipopt"]),
            reactions=list(d["reactions"]),
            overlaps=list(d.get("overlaps", [])),
        )


# The keys of stages.shell in result.json, in order; ShellStage keeps any others in `extra`.
_SHELL_SCALARS = (
    "ran",
    "initial_intersections",
    "intersections",
    "steps",
    "seconds",
    "min_clearance",
    "residual",
    "residual_before",
    "residual_tolerance",
    "at_rest",
)


@dataclass(eq=False)
class ShellStage(Mapping[str, Any]):
    """The shell stage of a result, typed, with numpy arrays.

    Built from (and written back as) the ``stages.shell`` dict of result.json
    (:meth:`from_dict` / :meth:`to_dict` round-trip); it also reads like that dict
    (``shell["mesh"]["vertices"]``) for code written against it. ``min_clearance`` is
    signed (m, < 0: faces overlap) and ``inf`` when no faces of two panels are near
    each other (``null`` in result.json)."""

    ran: bool = False
    initial_intersections: int = 0
    intersections: int = 0
    steps: int = 0
    seconds: float = 0.0
    min_clearance: float = math.inf
    residual: float | None = None  # N, largest free-vertex force
    residual_before: float | None = None
    residual_tolerance: float | None = None
    at_rest: bool | None = None
    overlaps: list[dict[str, Any]] = field(default_factory=list)
    panel_names: list[str] = field(default_factory=list)
    centrelines: list[np.ndarray] = field(default_factory=list)  # (n+1, 3) m per panel
    vertices: np.ndarray | None = None  # (V, 3) m, the mesh
    triangles: np.ndarray | None = None  # (T, 3)
    triangle_panels: np.ndarray | None = None  # (T,)
    static: dict[str, Any] | None = None  # the static solve's IPOPT status, iterations, ...
    energy: dict[str, float] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)  # keys this version does not know
    _keys: tuple[str, ...] | None = None  # the keys of the dict it was built from, in order

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ShellStage:
        if isinstance(d, ShellStage):
            return d
        kw: dict[str, Any] = {k: d[k] for k in _SHELL_SCALARS if k in d}
        if kw.get("min_clearance") is None:
            kw["min_clearance"] = math.inf
        panels = d.get("panels") or []
        mesh = d.get("mesh") or {}
        known = {*_SHELL_SCALARS, "overlaps", "panels", "mesh", "static", "energy"}
        return cls(
            **kw,
            overlaps=list(d.get("overlaps") or []),
            panel_names=[str(p.get("name", f"panel {k}")) for k, p in enumerate(panels)],
            centrelines=[np.asarray(p["vertices"], dtype=float).reshape(-1, 3) for p in panels],
            vertices=np.asarray(mesh["vertices"], dtype=float).reshape(-1, 3) if mesh else None,
            triangles=np.asarray(mesh["triangles"], dtype=np.int64).reshape(-1, 3) if mesh else None,
            triangle_panels=np.asarray(mesh["triangle_panels"], dtype=np.int64) if mesh else None,
            static=dict(d["static"]) if d.get("static") is not None else None,
            energy=dict(d.get("energy") or {}),
            extra={k: v for k, v in d.items() if k not in known},
            _keys=tuple(d.keys()),
        )

    def to_dict(self) -> dict[str, Any]:
        full: dict[str, Any] = {k: getattr(self, k) for k in _SHELL_SCALARS}
        full["overlaps"] = self.overlaps
        if self.centrelines:
            full["panels"] = [
                {"name": n, "vertices": c.tolist()} for n, c in zip(self.panel_names, self.centrelines, strict=True)
            ]
        if self.vertices is not None:
            full["mesh"] = {
                "vertices": self.vertices.tolist(),
                "triangles": np.asarray(self.triangles).tolist(),
                "triangle_panels": np.asarray(self.triangle_panels).tolist(),
            }
        full["static"] = self.static
        full["energy"] = self.energy
        full.update(self.extra)
        keys = self._keys if self._keys is not None else tuple(k for k, v in full.items() if v is not None and v != {})
        return {k: full[k] for k in keys if k in full}

    def _view(self) -> dict[str, Any]:
        view = self.__dict__.get("_cached")
        if view is None:
            view = self.to_dict()
            self.__dict__["_cached"] = view
        return cast(dict[str, Any], view)

    def __getitem__(self, key: str) -> Any:
        return self._view()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._view())

    def __len__(self) -> int:
        return len(self._view())


@dataclass
class Result:
    """What :func:`interlace.solve` returns: the design and each stage's outcome.

    ``stages`` maps "I", "II", "III" to :class:`StageResult` (numpy arrays per panel);
    ``shell`` is the :class:`ShellStage` when the shell check ran (after Stage III)."""

    design: Design
    stages: dict[str, StageResult]
    shell: ShellStage | None = None
    timings: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.shell, Mapping) and not isinstance(self.shell, ShellStage):
            self.shell = ShellStage.from_dict(self.shell)

    @property
    def final(self) -> StageResult:
        """The last rod stage (the shell stage, when it ran, is :attr:`shell`)."""
        return self.stages[[s for s in STAGES if s in self.stages][-1]]

    @property
    def final_stage(self) -> str:
        """Name of the stage the final geometry comes from: "shell" when it ran, else the last rod stage."""
        return "shell" if self.shell is not None and self.shell.centrelines else self.final.name

    def final_vertices(self) -> list[np.ndarray]:
        """Final centrelines: the shell stage's middle rows when it ran, else the last rod stage."""
        if self.shell is not None and self.shell.centrelines:
            return [np.asarray(c, dtype=float) for c in self.shell.centrelines]
        return [p.vertices for p in self.final.panels]

    def meshes(self, stage: str | None = None) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(panel name, vertices (V, 3), triangles (T, 3))`` per panel of a stage ("I",
        "II", "III", "shell"); default the final geometry (the shell's when it ran)."""
        from .export import shell_meshes, stage_meshes

        stage = stage or self.final_stage
        if stage == "shell":
            meshes = shell_meshes(self)
            if meshes is None:
                raise KeyError("the shell stage did not run (no shell meshes)")
            return list(meshes)
        if stage not in self.stages:
            raise KeyError(f"stage {stage!r} is not in this result (stages: {', '.join(self.stages)})")
        return list(stage_meshes(self, stage))

    def rod_stage(self, stage: str | None = None) -> StageResult:
        """A rod stage of this result (default the last); a KeyError naming the stages
        run for any other (e.g. "III" of a ``stages=("I",)`` run, or "shell", which has
        no rod stresses or reactions)."""
        if not stage:
            return self.final
        if stage not in self.stages:
            extra = " (the shell stage reports no stresses or reactions)" if stage == "shell" else ""
            raise KeyError(f"stage {stage!r} is not a rod stage of this result (stages: {', '.join(self.stages)}){extra}")
        return self.stages[stage]

    def stresses(self, stage: str | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Per panel name, the extreme-fibre stresses (Pa) at its interior vertices in a rod
        stage (default the last): ``weak_axis_bending``, ``strong_axis_bending``, ``torsional_shear``."""
        st = self.rod_stage(stage)
        return {p.name: s.stresses(p) for p, s in zip(self.design.panels, st.panels, strict=True)}

    def utilisation(self, stage: str | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Per panel name, ``bending`` and ``torsion`` utilisations (–) at its interior
        vertices (the report's rule, :data:`interlace.report.UTILISATION_RULE`)."""
        from .report import bending_utilisation, torsion_utilisation

        st = self.rod_stage(stage)
        return {
            p.name: {"bending": bending_utilisation(s, p), "torsion": torsion_utilisation(s, p)}
            for p, s in zip(self.design.panels, st.panels, strict=True)
        }

    def force_balance(self, stage: str | None = None) -> dict[str, float]:
        """Per panel name, |Σ forces| (N) on the panel in a rod stage (default the last):
        its two support reactions, its connector forces and its weight. At an
        equilibrium this is round-off; the CLI warns when it is not (see
        :data:`BALANCE_TOLERANCE`), so that no reported force goes unchecked."""

        st = self.rod_stage(stage)
        out: dict[str, float] = {}
        for k, p in enumerate(self.design.panels):
            f = np.add(st.reactions[k]["start"]["force"], st.reactions[k]["end"]["force"])
            for o in st.overlaps:
                c = np.asarray(o.get("connector_force", (0.0, 0.0, 0.0)), dtype=float)
                if o.get("over") == p.name:
                    f = f + c
                if o.get("under") == p.name:
                    f = f - c
            if self.design.gravity:
                f = f - np.array([0.0, 0.0, p.weight])
            out[p.name] = float(np.linalg.norm(f))
        return out

    def balance_warnings(self, stage: str | None = None) -> list[str]:
        """One line per panel whose forces do not balance (beyond :data:`BALANCE_TOLERANCE`
        of the largest force on it)."""
        st = self.rod_stage(stage)
        lines = []
        for k, (name, residual) in enumerate(self.force_balance(stage).items()):
            scale = max(
                float(np.linalg.norm(st.reactions[k]["start"]["force"])),
                float(np.linalg.norm(st.reactions[k]["end"]["force"])),
                1e-12,
            )
            if residual > BALANCE_TOLERANCE * scale:
                lines.append(
                    f"stage {st.name}: the forces on panel {name!r} (reactions, connector forces, "
                    f"weight) do not balance: |ΣF| = {residual:.3g} N, {residual / scale:.1%} of its largest reaction"
                )
        return lines

    def shell_warnings(self) -> list[str]:
        """One line where the shell stage's final state stores more than
        :data:`SHELL_STRAIN_WARNING` × the plate energy of the Stage III shape it started
        from: the stresses and utilisations reported are the rod stage's, and understate
        those of the final geometry there."""
        sh = self.shell
        if sh is None or not sh.get("ran"):
            return []
        ratio = sh.get("shell_to_plate_reference")
        if ratio is None or not ratio > SHELL_STRAIN_WARNING:
            return []
        energy = sh["energy"]
        elastic = energy["bend"] + energy["membrane"] + energy["gauss"]
        return [
            f"the shell stage's final state stores {ratio:.1f}x the plate energy of the Stage III shape "
            f"({elastic:.0f} J against {sh['plate_reference']:.0f} J): parting the panels strained them "
            f"far beyond the rod's shape, so the stresses and utilisations reported (stage "
            f"{self.final.name}'s) understate those of the final geometry. Larger offsets where the "
            "panels cross let the shell stage part them with less strain"
        ]

    def sag_warnings(self) -> list[str]:
        """One line per panel whose centreline in the last rod stage reaches below its
        lower support by more than :data:`SAG_WARNING` × its span: it hangs (its weight
        beyond what its bending stiffness holds up as an arch) where a design of actively
        bent panels means an arch."""
        lines = []
        for p, state in zip(self.design.panels, self.final.panels, strict=True):
            span = float(np.linalg.norm(np.subtract(p.end, p.start)))
            dip = min(p.start[2], p.end[2]) - float(np.min(state.vertices[:, 2]))
            if dip > SAG_WARNING * span:
                cause = (
                    f"its weight, {p.weight:.3g} N, is "
                    "more than its bending stiffness holds up as an arch of this span. A thicker or "
                    "shorter panel, or a smaller span, stands up"
                    if self.design.gravity
                    else "check its supports and twists"
                )
                lines.append(
                    f"stage {self.final.name}: panel {p.name!r} reaches {dip:.3g} m below its lower "
                    f"support ({dip / span:.0%} of its {span:.3g} m span): it hangs instead of arching "
                    f"up; {cause}"
                )
        return lines

    def warnings(self) -> list[str]:
        """What a run warns of: :meth:`balance_warnings`, :meth:`sag_warnings` and
        :meth:`shell_warnings`."""
        return self.balance_warnings() + self.sag_warnings() + self.shell_warnings()

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "interlace_version": package_version(),
            "units": {"length": "m", "force": "N", "energy": "J", "stress": "Pa", "angle": "rad"},
            "design": self.design.to_dict(),
            "stages": {k: v.to_dict(self.design) for k, v in self.stages.items()},
            "timings": self.timings,
        }
        if self.shell is not None:
            d["stages"]["shell"] = self.shell.to_dict()
        return d

    def save(self, directory: str | Path, saved: dict[str, Any] | None = None) -> Path:
        """Writes ``result.json`` (strict JSON: infinities as null) atomically into
        ``directory``; ``saved``: :meth:`to_dict`, if already made."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        write_atomic(directory / "result.json", dumps(saved if saved is not None else self.to_dict(), indent=1))
        return directory / "result.json"

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Reads a result.json (or the folder holding it); a file that is not one raises
        :class:`DesignError` naming what is wrong."""
        path = Path(path)
        if path.is_dir():
            path = path / "result.json"
        text = read_text_bounded(path, MAX_RESULT_BYTES)
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, RecursionError, ValueError) as e:
            raise DesignError(str(path), f"not a result.json: not valid JSON ({str(e)[:80]})") from None
        try:
            stages = {k: StageResult.from_dict(k, v) for k, v in d["stages"].items() if k in STAGES}
            shell = d["stages"].get("shell")
            design = design_from_dict(d["design"])
            timings = dict(d.get("timings", {}))
        except DesignError as e:
            raise DesignError(f"{path}: design", str(e).splitlines()[0]) from None
        except KeyError as e:
            raise DesignError(
                str(path), f"not a result.json of interlace: it has no field {short(str(e.args[0]))}"
            ) from None
        except (TypeError, ValueError, AttributeError, IndexError) as e:
            raise DesignError(
                str(path), f"not a result.json of interlace: {type(e).__name__} {str(e)[:80]}"
            ) from None
        if not stages:
            raise DesignError(str(path), "not a result.json of interlace: no rod stage in it")
        try:
            shell_stage = ShellStage.from_dict(shell) if shell else None
        except (KeyError, TypeError, ValueError) as e:
            raise DesignError(f"{path}: stages.shell", f"unreadable ({type(e).__name__} {str(e)[:80]})") from None
        return cls(design=design, stages=stages, shell=shell_stage, timings=timings)


def json_safe(x: Any) -> Any:
    """``x`` with every non-finite float replaced by None, numpy scalars and arrays as
    Python numbers and lists: what strict JSON can hold."""
    if isinstance(x, float | np.floating):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def dumps(x: Any, indent: int | None = 1) -> str:
    """Strict JSON (no NaN/Infinity tokens, which other languages' parsers reject):
    non-finite numbers become ``null``."""
    if indent == 1:
        with_indent = indented(x)
        if with_indent is not None:
            return with_indent
    try:
        return json.dumps(x, indent=indent, allow_nan=False)
    except (ValueError, TypeError):
        return json.dumps(json_safe(x), indent=indent, allow_nan=False)


class _Unusual(Exception):
    """A key that is no string: :func:`indented` leaves the document to ``json``."""


def indented(x: Any, ensure_ascii: bool = True) -> str | None:
    """``json.dumps(json_safe(x), indent=1, ensure_ascii=ensure_ascii)``, byte for byte,
    ~4× faster; None where a dict has a key that is no string (left to ``json``).

    With an indent, ``json`` encodes in pure Python, item by item (no C encoder for it):
    0.05–0.15 s a result.json or report.json. Here a list of plain numbers (the
    coordinates and series, most of the file) is joined in one call."""
    string = json.encoder.encode_basestring_ascii if ensure_ascii else json.encoder.encode_basestring
    out: list[str] = []
    put = out.append
    numbers = {float, int}

    def value(v: Any, pad: str) -> None:
        t = type(v)
        if t is str:
            put(string(v))
        elif t is float:
            put(float.__repr__(v) if math.isfinite(v) else "null")
        elif t is int:
            put(int.__repr__(v))
        elif v is None:
            put("null")
        elif v is True:
            put("true")
        elif v is False:
            put("false")
        elif t is dict:
            mapping(v, pad)
        elif t is list or t is tuple:
            sequence(v, pad)
        elif isinstance(v, np.ndarray):
            sequence(v.tolist(), pad)
        else:  # numpy's numbers and arrays, subclasses: as json_safe makes them
            safe = json_safe(v)
            if safe is not v:
                value(safe, pad)
            elif isinstance(v, str):
                put(string(v))
            elif isinstance(v, int):
                put(int.__repr__(v))
            else:
                raise TypeError(f"Object of type {type(v).__name__} is not JSON serializable")

    def sequence(v: Any, pad: str) -> None:
        if not v:
            put("[]")
            return
        inner = pad + " "
        if set(map(type, v)) <= numbers:  # plain numbers: one join
            text = ("," + inner).join(map(repr, v))
            if "n" in text:  # inf or nan (no digit, point, sign or e is an n): null
                text = ("," + inner).join(repr(e) if math.isfinite(e) else "null" for e in v)
            put("[" + inner + text + pad + "]")
            return
        if set(map(type, v)) == {list} and len(set(map(len, v))) == 1 and v[0]:
            # Rows of plain numbers, all as long (the coordinates): one format a row.
            if set(map(type, chain.from_iterable(v))) <= numbers:
                row = "[" + inner + " " + ("%r," + inner + " ") * (len(v[0]) - 1) + "%r" + inner + "]"
                text = ("," + inner).join(map(row.__mod__, map(tuple, v)))
                if "n" not in text:  # else an inf or nan: as below
                    put("[" + inner + text + pad + "]")
                    return
        put("[")
        for k, e in enumerate(v):
            put("," + inner if k else inner)
            value(e, inner)
        put(pad + "]")

    def mapping(v: dict[Any, Any], pad: str) -> None:
        if not v:
            put("{}")
            return
        inner = pad + " "
        put("{")
        for k, (key, e) in enumerate(v.items()):
            if not isinstance(key, str):
                raise _Unusual
            put("," + inner if k else inner)
            put(string(key))
            put(": ")
            value(e, inner)
        put(pad + "}")

    try:
        value(x, "\n")
    except _Unusual:
        return None
    return "".join(out)


def write_atomic(path: Path, text: str) -> None:
    """Writes a file so that readers see either the old file or the whole new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def replace_dir_atomic(staging: Path, target: Path) -> None:
    """Puts the complete folder ``staging`` in place of ``target`` in one step (see
    :func:`interlace.output.swap_in`); ``staging`` is gone afterwards."""
    from .output import swap_in

    swap_in(staging, target)
