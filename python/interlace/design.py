"""The design model: panels, supports, overlaps, material — validated, in SI units.

A design file is JSON (see ``interlace schema``). Everything is checked before any
solve; a problem raises one :class:`DesignError` naming the field path and value.

Conventions
-----------
* Each panel buckles upward (+z) in the vertical plane through its two supports.
* Its initial width direction ``n0`` is horizontal and normal to that plane, chosen
  so that the panel normal ``m2 = t × m1`` points to +z at the apex of the arch.
* End twists are right-handed about the direction start → end.
* "over" means on the ``m2`` side of the over panel (global +z for ``vertical``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DesignError

DEFAULT_EDGES = 60
GRAVITY = 9.81  # m/s²
_KINDS = ("stacked", "vertical", "proximity")


@dataclass(frozen=True)
class Material:
    """Linear elastic, isotropic section material (Pa, kg/m³)."""

    E: float = 8.0e9
    nu: float = 0.3
    rho: float = 500.0
    f_m: float = 24.0e6  # GL24h characteristic bending strength
    f_v: float = 3.5e6  # GL24h characteristic shear strength
    torsion: str = "thin_strip"

    @property
    def G(self) -> float:
        return self.E / (2.0 * (1.0 + self.nu))


@dataclass(frozen=True)
class Panel:
    name: str
    length: float
    width: float
    thickness: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    edges: int = DEFAULT_EDGES
    twist_deg: tuple[float, float] = (0.0, 0.0)
    material: Material = field(default_factory=Material)

    @property
    def span(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    @property
    def chord(self) -> np.ndarray:
        """Unit vector start → end."""
        c = np.subtract(self.end, self.start, dtype=float)
        return c / np.linalg.norm(c)

    @property
    def n0(self) -> np.ndarray:
        """Initial width direction: horizontal, normal to the vertical plane of the supports."""
        n = np.cross([0.0, 0.0, 1.0], self.chord)
        return n / np.linalg.norm(n)

    @property
    def up(self) -> np.ndarray:
        """In-plane direction normal to the chord, towards +z: where the arch buckles."""
        return np.cross(self.chord, self.n0)

    @property
    def edge_length(self) -> float:
        return self.length / self.edges

    @property
    def twist_rad(self) -> tuple[float, float]:
        return (math.radians(self.twist_deg[0]), math.radians(self.twist_deg[1]))


@dataclass(frozen=True)
class Overlap:
    over: str
    under: str
    handle: tuple[float, float, float]
    offset: float
    kind: str = "stacked"


@dataclass(frozen=True)
class ShellSettings:
    mode: str = "auto"
    rows: int | None = None
    max_steps: int | None = None


@dataclass(frozen=True)
class Design:
    panels: tuple[Panel, ...]
    overlaps: tuple[Overlap, ...] = ()
    material: Material = field(default_factory=Material)
    gravity: bool = False
    # Largest handle–centreline distance, as a fraction of that panel's length.
    handle_tolerance: float = 0.1
    shell: ShellSettings = field(default_factory=ShellSettings)
    name: str = ""
    description: str = ""

    def panel_index(self, name: str) -> int:
        for k, p in enumerate(self.panels):
            if p.name == name:
                return k
        raise KeyError(name)

    def with_edges(self, edges: int) -> Design:
        """The same design at another rod resolution (a coarser run for quick looks)."""
        return validate(replace(self, panels=tuple(replace(p, edges=edges) for p in self.panels)))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        if self.name:
            d["name"] = self.name
        if self.description:
            d["description"] = self.description
        d["material"] = asdict(self.material)
        d["gravity"] = self.gravity
        d["handle_tolerance"] = self.handle_tolerance
        d["shell"] = {k: v for k, v in asdict(self.shell).items() if v is not None}
        d["panels"] = []
        for p in self.panels:
            pd = asdict(p)
            pd["start"], pd["end"] = list(p.start), list(p.end)
            pd["twist_deg"] = list(p.twist_deg)
            if p.material == self.material:
                del pd["material"]
            d["panels"].append(pd)
        d["overlaps"] = [dict(asdict(o), handle=list(o.handle)) for o in self.overlaps]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


@cache
def schema() -> dict[str, Any]:
    """The JSON Schema of design files."""
    text = resources.files("interlace").joinpath("schema/design.schema.json").read_text("utf-8")
    return json.loads(text)


def load(path: str | Path) -> Design:
    """Reads and validates a design file; raises :class:`DesignError` on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DesignError(str(p), "no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DesignError(str(p), f"cannot read the file ({e})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise DesignError(str(p), f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    return from_dict(data)


def from_dict(data: Any) -> Design:
    """Builds a validated :class:`Design` from parsed JSON."""
    _check_finite(data, "")
    _check_schema(data)
    mat = _material(data.get("material", {}), Material())
    panels = []
    for k, pd in enumerate(data["panels"]):
        panels.append(
            Panel(
                name=pd["name"],
                length=float(pd["length"]),
                width=float(pd["width"]),
                thickness=float(pd["thickness"]),
                start=tuple(float(v) for v in pd["start"]),
                end=tuple(float(v) for v in pd["end"]),
                edges=int(pd.get("edges", DEFAULT_EDGES)),
                twist_deg=tuple(float(v) for v in pd.get("twist_deg", (0.0, 0.0))),
                material=_material(pd.get("material", {}), mat, f"panels[{k}].material"),
            )
        )
    overlaps = tuple(
        Overlap(
            over=od["over"],
            under=od["under"],
            handle=tuple(float(v) for v in od["handle"]),
            offset=float(od["offset"]),
            kind=od.get("kind", "stacked"),
        )
        for od in data.get("overlaps", [])
    )
    sd = data.get("shell", {})
    design = Design(
        panels=tuple(panels),
        overlaps=overlaps,
        material=mat,
        gravity=bool(data.get("gravity", False)),
        handle_tolerance=float(data.get("handle_tolerance", 0.1)),
        shell=ShellSettings(mode=sd.get("mode", "auto"), rows=sd.get("rows"), max_steps=sd.get("max_steps")),
        name=data.get("name", ""),
        description=data.get("description", ""),
    )
    return validate(design)


def validate(design: Design) -> Design:
    """Checks what a schema cannot: physics ranges, names, the diagram's consistency."""
    _check_material(design.material, "material")
    names: dict[str, int] = {}
    for k, p in enumerate(design.panels):
        path = f"panels[{k}]"
        if p.name in names:
            raise DesignError(
                f"{path}.name",
                f"{p.name!r} is used by panels[{names[p.name]}] too; names must be unique",
                p.name,
            )
        names[p.name] = k
        _check_material(p.material, f"{path}.material")
        for fld in ("length", "width", "thickness"):
            v = getattr(p, fld)
            if not (math.isfinite(v) and v > 0):
                raise DesignError(
                    f"{path}.{fld}", f"{v!r} is not allowed: must be a finite number > 0 (m)", v
                )
        if p.thickness > p.width:
            raise DesignError(
                f"{path}.thickness",
                f"{p.thickness} m is thicker than the width {p.width} m; a panel has t ≤ w (swapped?)",
                p.thickness,
            )
        if not 6 <= p.edges <= 2000:
            raise DesignError(f"{path}.edges", f"{p.edges} is not allowed: must be from 6 to 2000", p.edges)
        span = p.span
        if span <= 1e-9 * p.length:
            raise DesignError(
                f"{path}.end", f"{list(p.end)} coincides with start: the span must be > 0", list(p.end)
            )
        if span >= p.length:
            raise DesignError(
                f"{path}.end",
                f"span |end − start| = {span:.6g} m must be shorter than length {p.length:.6g} m "
                "(the panel is bent by bringing its ends closer)",
                list(p.end),
            )
        if abs(p.chord[2]) > 0.98:
            raise DesignError(
                f"{path}.end",
                f"{list(p.end)} is (nearly) vertically above/below start {list(p.start)}: "
                "the vertical plane of the supports is undefined",
                list(p.end),
            )
    pairs: dict[tuple[str, str], list[int]] = {}
    for j, o in enumerate(design.overlaps):
        path = f"overlaps[{j}]"
        for role in ("over", "under"):
            name = getattr(o, role)
            if name not in names:
                raise DesignError(
                    f"{path}.{role}", f"{name!r} is not a panel name (panels: {', '.join(names)})", name
                )
        if o.over == o.under:
            raise DesignError(
                f"{path}.under", f"{o.under!r} is also 'over': an overlap needs two panels", o.under
            )
        if o.kind not in _KINDS:
            raise DesignError(f"{path}.kind", f"{o.kind!r} is not one of {', '.join(_KINDS)}", o.kind)
        if not (math.isfinite(o.offset) and o.offset > 0):
            raise DesignError(f"{path}.offset", f"{o.offset!r} is not allowed: must be > 0 (m)", o.offset)
        h = np.asarray(o.handle, dtype=float)
        for role in ("over", "under"):
            p = design.panels[names[getattr(o, role)]]
            # Any curve of length L through both supports lies in this ellipsoid.
            reach = np.linalg.norm(h - p.start) + np.linalg.norm(h - p.end)
            if reach > p.length * (1 + 2 * design.handle_tolerance):
                raise DesignError(
                    f"{path}.handle",
                    f"{list(o.handle)} is out of reach of panel {p.name!r} "
                    f"(|h − start| + |h − end| = {reach:.3f} m > length {p.length} m)",
                    list(o.handle),
                )
        pairs.setdefault((o.over, o.under), []).append(j)
    for (a, b), js in pairs.items():
        for j in js:
            hj = np.asarray(design.overlaps[j].handle)
            for i in pairs.get((b, a), []):
                near = design.handle_tolerance * min(
                    design.panels[names[a]].length, design.panels[names[b]].length
                )
                if np.linalg.norm(hj - np.asarray(design.overlaps[i].handle)) <= near:
                    raise DesignError(
                        f"overlaps[{max(i, j)}]",
                        f"{a!r} > {b!r} at overlaps[{j}] and {b!r} > {a!r} at overlaps[{i}] "
                        "name the same crossing: one order per crossing",
                    )
            for i in js:
                if i < j and np.linalg.norm(hj - np.asarray(design.overlaps[i].handle)) <= 1e-9:
                    raise DesignError(f"overlaps[{j}]", f"duplicates overlaps[{i}]")
    if design.shell.mode not in ("auto", "always", "never"):
        raise DesignError("shell.mode", f"{design.shell.mode!r} is not one of auto, always, never")
    return design


def _material(d: dict[str, Any], base: Material, path: str = "material") -> Material:
    m = replace(base, **{k: (float(v) if k != "torsion" else v) for k, v in d.items()})
    _check_material(m, path)
    return m


def _check_material(m: Material, path: str) -> None:
    if not (math.isfinite(m.E) and m.E > 0):
        raise DesignError(f"{path}.E", f"{m.E!r} is not allowed: must be > 0 (Pa)", m.E)
    if m.E < 1.0e6:
        raise DesignError(
            f"{path}.E",
            f"{m.E:g} Pa is not a structural material; E is in pascals (timber: 8.0e9, i.e. 8000 MPa)",
            m.E,
        )
    if not (-1.0 < m.nu < 0.5):
        raise DesignError(f"{path}.nu", f"{m.nu!r} is not allowed: must be in (-1, 0.5)", m.nu)
    for fld in ("rho", "f_m", "f_v"):
        v = getattr(m, fld)
        if not (math.isfinite(v) and v > 0):
            raise DesignError(f"{path}.{fld}", f"{v!r} is not allowed: must be > 0", v)
    if m.torsion not in ("thin_strip", "saint_venant"):
        raise DesignError(
            f"{path}.torsion", f"{m.torsion!r} is not one of thin_strip, saint_venant", m.torsion
        )


def _check_finite(x: Any, path: str) -> None:
    if isinstance(x, float) and not math.isfinite(x):
        raise DesignError(path or "(root)", f"{x!r} is not allowed: numbers must be finite", x)
    if isinstance(x, dict):
        for k, v in x.items():
            _check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _check_finite(v, f"{path}[{i}]")


def _json_path(parts: Any) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _check_schema(data: Any) -> None:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    errors = sorted(
        validator.iter_errors(data), key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path)))
    )
    if not errors:
        return
    e = jsonschema.exceptions.best_match(errors)
    path = _json_path(e.absolute_path) or "(root)"
    if e.validator == "additionalProperties":
        allowed = sorted(e.schema.get("properties", {}))
        extra = sorted(set(e.instance) - set(allowed))
        raise DesignError(path, f"unknown field {extra[0]!r} (allowed: {', '.join(allowed)})", extra[0])
    if e.validator == "required":
        missing = [r for r in e.validator_value if r not in e.instance]
        raise DesignError(path, f"missing required field {missing[0]!r}", None)
    if e.validator in ("exclusiveMinimum", "minimum", "exclusiveMaximum", "maximum"):
        op = {"exclusiveMinimum": ">", "minimum": "≥", "exclusiveMaximum": "<", "maximum": "≤"}[e.validator]
        raise DesignError(
            path, f"{e.instance!r} is not allowed: must be {op} {e.validator_value}", e.instance
        )
    if e.validator == "enum":
        raise DesignError(
            path, f"{e.instance!r} is not one of {', '.join(map(str, e.validator_value))}", e.instance
        )
    if e.validator in ("minItems", "maxItems") and e.schema.get("minItems") == e.schema.get("maxItems"):
        raise DesignError(
            path, f"{e.instance!r} must have exactly {e.schema['minItems']} numbers", e.instance
        )
    raise DesignError(path, e.message, e.instance)
