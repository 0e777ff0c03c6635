"""The design model: panels, supports, overlaps, material — validated, in SI units.

A design file is JSON (see ``interlace schema``). A :class:`Design` is validated
whenever it is constructed (from a file, a dict or in code, and by every ``with_*``
update): every problem is reported at once, one line each naming the field path and
the (shortened) value, with a suggestion for misspelt keys and names. See
:data:`LIMITS` for the input limits.

Conventions
-----------
* Each panel buckles upward (+z) in the vertical plane through its two supports.
* Its initial width direction ``n0`` is horizontal and normal to that plane, chosen
  so that the panel normal ``m2 = t × m1`` points to +z at the apex of the arch.
* End twists are right-handed about the direction start → end.
* "over" means on the ``m2`` side of the over panel (global +z for ``vertical``).
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import os
import re
import stat
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np

from .errors import DesignError, short

DEFAULT_EDGES = 60
GRAVITY = 9.81  # m/s²
_KINDS = ("stacked", "vertical", "proximity")

# Input limits, enforced before anything is solved (README: "Errors and exit codes").
# Sizes are physical sanity bounds for timber panels, far outside any real design.
LIMITS: dict[str, Any] = {
    "file_bytes": 10_000_000,  # a design file (the largest example is ~10 kB)
    "json_depth": 16,  # nesting of a design file (the schema needs 4)
    "number_chars": 40,  # characters of one number in a design file
    "panels": 500,
    "overlaps": 5000,
    "edges_total": 50_000,  # rod edges over all panels (each panel: 6..2000)
    "name_chars": 100,  # panel and design names
    "twist_deg": 360.0,  # |end twist| per end: one turn
    "coordinate_m": 1.0e8,  # |x|, |y|, |z| of supports and handles
    "length_m": (1.0e-3, 1.0e3),
    "section_m": (1.0e-5, 10.0),  # width and thickness
    "E_Pa": (1.0e6, 1.0e13),
    "rho_kg_m3": (1.0e-3, 1.0e5),
    "strength_Pa": (1.0, 1.0e12),  # f_m, f_v
    "handle_tolerance": 10.0,  # a fraction of the panel length
}
MAX_ERRORS_SHOWN = 30


def _plain_numbers(obj: Any) -> None:
    """Numpy scalars in a frozen dataclass's fields as Python numbers: a design built from
    numpy values (np.float32(8.0), np.int64(16)) validated but failed at to_json()."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.generic):
            object.__setattr__(obj, f.name, v.item())


@dataclass(frozen=True)
class Material:
    """Linear elastic, isotropic section material (Pa, kg/m³)."""

    E: float = 8.0e9
    nu: float = 0.3
    rho: float = 500.0
    f_m: float = 24.0e6  # GL24h characteristic bending strength
    f_v: float = 3.5e6  # GL24h characteristic shear strength
    torsion: str = "thin_strip"

    def __post_init__(self) -> None:
        _plain_numbers(self)

    @property
    def G(self) -> float:
        return self.E / (2.0 * (1.0 + self.nu))


def _vec(v: Any) -> Any:
    """A sequence of numbers as a tuple of floats; anything else unchanged (validation
    reports it with its path)."""
    if isinstance(v, str | bytes) or not isinstance(v, Iterable):
        return v
    try:
        items = list(v)
    except TypeError:
        return v
    if all(isinstance(x, numbers.Real) and not isinstance(x, bool) for x in items):
        return tuple(float(x) for x in items)
    return tuple(items)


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

    def __post_init__(self) -> None:
        _plain_numbers(self)
        for name in ("start", "end", "twist_deg"):
            object.__setattr__(self, name, _vec(getattr(self, name)))

    @property
    def span(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    @property
    def chord(self) -> np.ndarray:
        """Unit vector start → end."""
        c = np.subtract(self.end, self.start, dtype=float)
        return c / float(np.linalg.norm(c))

    @property
    def n0(self) -> np.ndarray:
        """Initial width direction: horizontal, normal to the vertical plane of the supports."""
        n = np.cross([0.0, 0.0, 1.0], self.chord)
        return n / float(np.linalg.norm(n))

    @property
    def up(self) -> np.ndarray:
        """In-plane direction normal to the chord, towards +z: where the arch buckles."""
        return np.cross(self.chord, self.n0)

    @property
    def edge_length(self) -> float:
        return self.length / self.edges

    @property
    def weight(self) -> float:
        """Self-weight (N): ρ·g·w·t·L."""
        return self.material.rho * GRAVITY * self.width * self.thickness * self.length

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
    connector_diameter: float | None = None  # m, the drilled hole; None: fabrication's default

    def __post_init__(self) -> None:
        _plain_numbers(self)
        object.__setattr__(self, "handle", _vec(self.handle))


@dataclass(frozen=True)
class ShellSettings:
    mode: str = "auto"
    rows: int | None = None
    max_steps: int | None = None

    def __post_init__(self) -> None:
        _plain_numbers(self)


@dataclass(frozen=True)
class Design:
    """A validated design: constructing one (directly, by :func:`from_dict`, :func:`load`
    or a ``with_*`` update) raises :class:`DesignError` listing every problem."""

    panels: tuple[Panel, ...]
    overlaps: tuple[Overlap, ...] = ()
    material: Material = field(default_factory=Material)
    gravity: bool = False
    # Largest handle–centreline distance, as a fraction of that panel's length.
    handle_tolerance: float = 0.1
    shell: ShellSettings = field(default_factory=ShellSettings)
    name: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        _plain_numbers(self)
        for name in ("panels", "overlaps"):
            v = getattr(self, name)
            if isinstance(v, list):
                object.__setattr__(self, name, tuple(v))
        validate(self)

    def panel_index(self, name: str) -> int:
        index = _panel_indices(self)
        if name not in index:
            raise KeyError(name)
        return index[name]

    def with_edges(self, edges: int) -> Design:
        """The same design at another rod resolution (a coarser run for quick looks)."""
        return replace(self, panels=tuple(replace(p, edges=edges) for p in self.panels))

    def with_panel(self, name: str, **changes: Any) -> Design:
        """The same design with panel ``name``'s fields changed, e.g.
        ``design.with_panel("P1", twist_deg=(0, 30))``; ``material`` may be a dict of
        material fields to change."""
        k = self._index_or_error(name)
        p = self.panels[k]
        _check_keywords(f"with_panel({name!r})", changes, Panel)
        if isinstance(changes.get("material"), dict):
            _check_keywords(f"with_panel({name!r}).material", changes["material"], Material)
            changes["material"] = replace(p.material, **changes["material"])
        panels = list(self.panels)
        panels[k] = replace(p, **changes)
        return replace(self, panels=tuple(panels))

    def with_overlap(self, which: int | tuple[str, str], **changes: Any) -> Design:
        """The same design with one overlap's fields changed; ``which`` is its index or
        its ``(over, under)`` names, e.g. ``design.with_overlap(("P1", "P2"), offset=0.25)``."""
        _check_keywords("with_overlap", changes, Overlap)
        if isinstance(which, tuple):
            js = [j for j, o in enumerate(self.overlaps) if (o.over, o.under) == tuple(which)]
            if len(js) != 1:
                raise DesignError(
                    "overlaps",
                    f"{len(js)} overlaps have over, under = {short(which)}: give the index instead",
                    which,
                )
            which = js[0]
        if not (isinstance(which, int) and 0 <= which < len(self.overlaps)):
            raise DesignError("overlaps", f"{short(which)} is not an overlap index (0..{len(self.overlaps) - 1})")
        overlaps = list(self.overlaps)
        overlaps[which] = replace(overlaps[which], **changes)
        return replace(self, overlaps=tuple(overlaps))

    def with_material(self, **changes: Any) -> Design:
        """The same design with the default material's fields changed (panels that used
        the default follow it; per-panel overrides stay)."""
        _check_keywords("with_material", changes, Material)
        m = replace(self.material, **changes)
        panels = tuple(replace(p, material=m) if p.material == self.material else p for p in self.panels)
        return replace(self, material=m, panels=panels)

    def _index_or_error(self, name: str) -> int:
        index = _panel_indices(self)
        if name not in index:
            raise DesignError("panels", f"{short(name)} is not a panel name{_did_you_mean(name, index)}", name)
        return index[name]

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
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)


def _panel_indices(design: Design) -> dict[str, int]:
    # Cached on the (frozen) instance: panel_index is called per overlap and per coupling.
    cached = design.__dict__.get("_names")
    if cached is None:
        cached = {}
        for k, p in enumerate(design.panels):
            cached.setdefault(getattr(p, "name", None), k)
        object.__setattr__(design, "_names", cached)
    return cast(dict[str, int], cached)


def _check_keywords(where: str, changes: dict[str, Any], cls: type) -> None:
    allowed = [f.name for f in fields(cls)]
    bad = [k for k in changes if k not in allowed]
    if bad:
        raise DesignError(
            where,
            f"unknown field {short(bad[0])}{_did_you_mean(bad[0], allowed)} (fields: {', '.join(allowed)})",
            bad[0],
        )


def _did_you_mean(word: Any, choices: Iterable[Any]) -> str:
    if not isinstance(word, str) or len(word) > 200:
        return ""
    options = [c for c in choices if isinstance(c, str)]
    if len(options) > 5000:
        return ""
    folded = [c for c in options if c.casefold() == word.casefold()]
    m = folded or difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


@cache
def schema() -> dict[str, Any]:
    """The JSON Schema of design files."""
    text = resources.files("interlace").joinpath("schema/design.schema.json").read_text("utf-8")
    return cast(dict[str, Any], json.loads(text))


class _NumberTooLong(ValueError):
    pass


def _parse_number(token: str, kind: type) -> Any:
    if len(token) > LIMITS["number_chars"]:
        raise _NumberTooLong(token)
    return kind(token)


def parse_json(text: str, where: str) -> Any:
    """Strict JSON with the design file's limits: no NaN/Infinity, numbers of at most
    ``LIMITS["number_chars"]`` characters, nesting at most ``LIMITS["json_depth"]``."""

    def constant(name: str) -> Any:
        raise DesignError(where, f"{name} is not allowed: JSON numbers must be finite", name)

    try:
        data = json.loads(
            text,
            parse_int=lambda t: _parse_number(t, int),
            parse_float=lambda t: _parse_number(t, float),
            parse_constant=constant,
        )
    except _NumberTooLong as e:
        raise DesignError(
            where, f"a number of {len(str(e))} characters: at most {LIMITS['number_chars']} are allowed"
        ) from None
    except json.JSONDecodeError as e:
        raise DesignError(where, f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    except RecursionError:
        raise DesignError(where, f"nested too deeply (at most {LIMITS['json_depth']} levels)") from None
    _check_depth(data, where)
    return data


def _check_depth(data: Any, where: str) -> None:
    stack = [(data, 1)]
    while stack:  # iterative: no recursion limit to hit
        x, depth = stack.pop()
        if depth > LIMITS["json_depth"]:
            raise DesignError(where, f"nested too deeply (at most {LIMITS['json_depth']} levels)")
        if isinstance(x, dict):
            stack.extend((v, depth + 1) for v in x.values())
        elif isinstance(x, list):
            stack.extend((v, depth + 1) for v in x)


def read_text_bounded(path: Path, limit: int, what: str = "file") -> str:
    """Reads a regular file of at most ``limit`` bytes as UTF-8; refuses devices and FIFOs
    (which could block or never end) without opening them."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise DesignError(str(path), "no such file") from None
    except OSError as e:
        raise DesignError(str(path), f"cannot read the {what} ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a device, FIFO or socket)"
        raise DesignError(str(path), f"cannot read the {what}: {kind}")
    if st.st_size > limit:
        raise DesignError(str(path), f"is {st.st_size} bytes: a {what} may have at most {limit} bytes")
    try:
        with open(path, "rb") as f:
            raw = f.read(limit + 1)
    except OSError as e:
        raise DesignError(str(path), f"cannot read the {what} ({e.strerror})") from None
    if len(raw) > limit:
        raise DesignError(str(path), f"a {what} may have at most {limit} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DesignError(str(path), f"cannot read the {what} ({e.reason} at byte {e.start}: not UTF-8)") from None


def load(path: str | Path) -> Design:
    """Reads and validates a design file; raises :class:`DesignError` on any problem."""
    p = Path(path)
    text = read_text_bounded(p, LIMITS["file_bytes"])
    return from_dict(parse_json(text, str(p)))


def from_dict(data: Any) -> Design:
    """Builds a validated :class:`Design` from parsed JSON."""
    _check_depth(data, "(root)")
    errors = _Errors()
    _check_finite(data, errors)
    _check_schema(data, errors)
    errors.raise_if_any()
    d = cast(dict[str, Any], data)
    mat = replace(Material(), **d.get("material", {}))
    panels = []
    for pd in d["panels"]:
        panels.append(
            Panel(
                name=pd["name"],
                length=float(pd["length"]),
                width=float(pd["width"]),
                thickness=float(pd["thickness"]),
                start=tuple(float(v) for v in pd["start"]),  # type: ignore[arg-type]
                end=tuple(float(v) for v in pd["end"]),  # type: ignore[arg-type]
                edges=int(pd.get("edges", DEFAULT_EDGES)),
                twist_deg=tuple(float(v) for v in pd.get("twist_deg", (0.0, 0.0))),  # type: ignore[arg-type]
                material=replace(mat, **pd.get("material", {})),
            )
        )
    overlaps = tuple(
        Overlap(
            over=od["over"],
            under=od["under"],
            handle=tuple(float(v) for v in od["handle"]),  # type: ignore[arg-type]
            offset=float(od["offset"]),
            kind=od.get("kind", "stacked"),
            connector_diameter=od.get("connector_diameter"),
        )
        for od in d.get("overlaps", [])
    )
    sd = d.get("shell", {})
    return Design(
        panels=tuple(panels),
        overlaps=overlaps,
        material=mat,
        gravity=bool(d.get("gravity", False)),
        handle_tolerance=float(d.get("handle_tolerance", 0.1)),
        shell=ShellSettings(mode=sd.get("mode", "auto"), rows=sd.get("rows"), max_steps=sd.get("max_steps")),
        name=d.get("name", ""),
        description=d.get("description", ""),
    )


class _Errors:
    """Collects (path, message) pairs; raises them all as one DesignError."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str, Any]] = []

    def add(self, path: str, message: str, value: Any = None) -> None:
        self.items.append((path, message, value))

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self) -> None:
        if not self.items:
            return
        seen: set[tuple[str, str]] = set()
        lines = []
        self.items.sort(key=lambda item: _path_key(item[0]))
        for path, message, _ in self.items:
            if (path, message) not in seen:
                seen.add((path, message))
                lines.append((path, message))
        if len(lines) > MAX_ERRORS_SHOWN:
            more = len(lines) - MAX_ERRORS_SHOWN
            lines = lines[:MAX_ERRORS_SHOWN] + [("", f"… and {more} more errors")]
        path, message, value = self.items[0]
        raise DesignError(path, message, value, errors=lines)


_TOP_ORDER = ("(root)", "name", "description", "material", "gravity", "handle_tolerance", "shell", "panels", "overlaps")


def _path_key(path: str) -> tuple[Any, ...]:
    """Sorts error paths as they appear in a design file: top-level fields in the
    schema's order, then array indices numerically."""
    head = path.split(".", 1)[0].split("[", 1)[0]
    rank = _TOP_ORDER.index(head) if head in _TOP_ORDER else len(_TOP_ORDER)
    parts = re.split(r"[.\[\]]+", path)
    return (rank, *((0, int(t), "") if t.isdigit() else (1, 0, t) for t in parts if t))


def _real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _number(errors: _Errors, path: str, v: Any, lo: float, hi: float, unit: str, lo_open: bool = True) -> bool:
    """Checks lo < v ≤ hi (lo ≤ v with ``lo_open=False``); True if v is such a number."""
    if not _real(v):
        errors.add(path, f"{short(v)} is not a number", v)
        return False
    f = float(v)
    if not math.isfinite(f):
        errors.add(path, f"{short(v)} is not allowed: numbers must be finite", v)
        return False
    low_ok = f > lo if lo_open else f >= lo
    if not (low_ok and f <= hi):
        errors.add(path, f"{short(v)} is not allowed: must be a finite number in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}".rstrip(), v)
        return False
    return True


def _name(errors: _Errors, path: str, v: Any, required: bool = True) -> bool:
    if not isinstance(v, str):
        errors.add(path, f"{short(v)} is not a string", v)
        return False
    if required and not v:
        errors.add(path, "'' is not allowed: a name must not be empty", v)
        return False
    if len(v) > LIMITS["name_chars"]:
        errors.add(path, f"{short(v)} is too long: at most {LIMITS['name_chars']} characters", v)
        return False
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        errors.add(path, f"{short(v)} holds a lone surrogate: not valid text", v)
        return False
    if any(ord(c) < 32 or ord(c) == 127 for c in v):
        errors.add(path, f"{short(v)} holds control characters", v)
        return False
    return True


def validate(design: Design) -> Design:
    """Checks a design completely: types, physical ranges and limits, names, the
    diagram's consistency. Raises one :class:`DesignError` listing every problem."""
    errors = _Errors()
    _check_design(design, errors)
    errors.raise_if_any()
    return design


def _check_design(design: Design, errors: _Errors) -> None:
    if not _name(errors, "name", design.name, required=False):
        pass
    if not isinstance(design.description, str) or len(design.description) > 10_000:
        errors.add("description", f"{short(design.description)}: must be a string of at most 10000 characters")
    if not isinstance(design.gravity, bool):
        errors.add("gravity", f"{short(design.gravity)} is not of type 'boolean'", design.gravity)
    _number(errors, "handle_tolerance", design.handle_tolerance, 0.0, LIMITS["handle_tolerance"], "(a fraction of the panel length)")
    material_ok = False
    if isinstance(design.material, Material):
        material_ok = _check_material(design.material, "material", errors)
    else:
        errors.add("material", f"{short(design.material)} is not a Material")
    _check_shell(design.shell, errors)
    if not isinstance(design.panels, tuple) or not design.panels:
        errors.add("panels", f"{short(design.panels)}: at least one panel is needed")
        return
    if len(design.panels) > LIMITS["panels"]:
        errors.add("panels", f"{len(design.panels)} panels: at most {LIMITS['panels']} are allowed")
        return
    names: dict[str, int] = {}
    usable: dict[str, Panel] = {}
    total_edges = 0
    for k, p in enumerate(design.panels):
        path = f"panels[{k}]"
        if not isinstance(p, Panel):
            errors.add(path, f"{short(p)} is not a Panel")
            continue
        if _name(errors, f"{path}.name", p.name):
            if p.name in names:
                errors.add(
                    f"{path}.name", f"{short(p.name)} is used by panels[{names[p.name]}] too; names must be unique", p.name
                )
            else:
                names[p.name] = k
        if _check_panel(p, path, errors, design.gravity, design.material, material_ok):
            total_edges += p.edges
            if isinstance(p.name, str):
                usable.setdefault(p.name, p)
    if total_edges > LIMITS["edges_total"]:
        errors.add("panels", f"{total_edges} rod edges in all: at most {LIMITS['edges_total']} are allowed")
    _check_overlaps(design, names, usable, errors)


def _check_shell(s: Any, errors: _Errors) -> None:
    if not isinstance(s, ShellSettings):
        errors.add("shell", f"{short(s)} is not a ShellSettings")
        return
    if s.mode not in ("auto", "always", "never"):
        errors.add("shell.mode", f"{short(s.mode)} is not one of auto, always, never{_did_you_mean(s.mode, ('auto', 'always', 'never'))}", s.mode)
    if s.rows is not None and not (isinstance(s.rows, int) and not isinstance(s.rows, bool) and 3 <= s.rows <= 63):
        errors.add("shell.rows", f"{short(s.rows)} is not allowed: must be an integer from 3 to 63", s.rows)
    if s.max_steps is not None and not (
        isinstance(s.max_steps, int) and not isinstance(s.max_steps, bool) and 1 <= s.max_steps <= 10_000_000
    ):
        errors.add("shell.max_steps", f"{short(s.max_steps)} is not allowed: must be an integer from 1 to 10000000", s.max_steps)


def _vector(errors: _Errors, path: str, v: Any, n: int, bound: float, unit: str) -> bool:
    if not (isinstance(v, tuple) and len(v) == n):
        errors.add(path, f"{short(v)} must have exactly {n} numbers", v)
        return False
    ok = True
    for i, x in enumerate(v):
        ok &= _number(errors, f"{path}[{i}]", x, -bound, bound, unit, lo_open=False)
    return ok


def _check_panel(
    p: Panel, path: str, errors: _Errors, gravity: bool, inherited: Any, material_ok: bool
) -> bool:
    """Checks one panel; True if it is sound enough for the overlap checks."""
    ok = True
    if isinstance(p.material, Material):
        # A panel on the design's material has its errors reported once, at "material".
        if p.material != inherited:
            ok &= _check_material(p.material, f"{path}.material", errors)
        else:
            ok &= material_ok
    else:
        errors.add(f"{path}.material", f"{short(p.material)} is not a Material")
        ok = False
    lo, hi = LIMITS["length_m"]
    ok &= _number(errors, f"{path}.length", p.length, 0.0, hi, "m")
    if ok and p.length < lo:
        errors.add(f"{path}.length", f"{p.length!r} m is shorter than {lo:g} m: not a panel", p.length)
        ok = False
    lo, hi = LIMITS["section_m"]
    section_ok = True
    for fld in ("width", "thickness"):
        v = getattr(p, fld)
        if _number(errors, f"{path}.{fld}", v, 0.0, hi, "m"):
            if v < lo:
                errors.add(f"{path}.{fld}", f"{v!r} m is thinner than {lo:g} m: not a panel section", v)
                section_ok = False
        else:
            section_ok = False
    if section_ok and p.thickness > p.width:
        errors.add(
            f"{path}.thickness",
            f"{p.thickness} m is thicker than the width {p.width} m; a panel has t ≤ w (swapped?)",
            p.thickness,
        )
        section_ok = False
    ok &= section_ok
    if not (isinstance(p.edges, int | np.integer) and not isinstance(p.edges, bool)):
        errors.add(f"{path}.edges", f"{short(p.edges)} is not of type 'integer'", p.edges)
        ok = False
    elif not 6 <= p.edges <= 2000:
        errors.add(f"{path}.edges", f"{p.edges} is not allowed: must be from 6 to 2000", p.edges)
        ok = False
    tw = LIMITS["twist_deg"]
    if isinstance(p.twist_deg, tuple) and len(p.twist_deg) == 2:
        for i, x in enumerate(p.twist_deg):
            if _real(x) and math.isfinite(float(x)) and abs(float(x)) > tw:
                errors.add(
                    f"{path}.twist_deg[{i}]", f"{short(x)}° is beyond one turn: |twist| ≤ {tw:g}° per end", x
                )
                ok = False
            elif not _number(errors, f"{path}.twist_deg[{i}]", x, -tw, tw, "°", lo_open=False):
                ok = False
    else:
        errors.add(f"{path}.twist_deg", f"{short(p.twist_deg)} must have exactly 2 numbers", p.twist_deg)
        ok = False
    bound = LIMITS["coordinate_m"]
    ends_ok = _vector(errors, f"{path}.start", p.start, 3, bound, "m")
    ends_ok &= _vector(errors, f"{path}.end", p.end, 3, bound, "m")
    if not (ok and ends_ok):
        return False
    # Section stiffness and weight, as the kernel computes them: they must be finite and
    # non-zero (a section of 1e-100 m would "converge" with zero energy).
    m = p.material
    b_weak = m.E * p.width * p.thickness**3 / 12.0
    b_strong = m.E * p.thickness * p.width**3 / 12.0
    weight = p.weight
    for what, v in (("weak-axis bending stiffness", b_weak), ("strong-axis bending stiffness", b_strong)):
        if not (math.isfinite(v) and v > 1e-300 and v / p.length**2 > 0):
            errors.add(f"{path}.thickness", f"the {what} E·w·t³/12 = {v:.3g} N·m² is not usable", p.thickness)
            return False
    if gravity and not math.isfinite(weight):
        errors.add(f"{path}.material.rho", f"the self-weight {weight:.3g} N is not finite", m.rho)
        return False
    span = p.span
    if span <= 1e-9 * p.length:
        errors.add(f"{path}.end", f"{list(p.end)} coincides with start: the span must be > 0", list(p.end))
        return False
    if span >= p.length:
        errors.add(
            f"{path}.end",
            f"span |end − start| = {span:.6g} m must be shorter than length {p.length:.6g} m "
            "(the panel is bent by bringing its ends closer)",
            list(p.end),
        )
        return False
    if abs(p.chord[2]) > 0.98:
        errors.add(
            f"{path}.end",
            f"{list(p.end)} is (nearly) vertically above/below start {list(p.start)}: "
            "the vertical plane of the supports is undefined",
            list(p.end),
        )
        return False
    return True


def _check_overlaps(design: Design, names: dict[str, int], usable: dict[str, Panel], errors: _Errors) -> None:
    if not isinstance(design.overlaps, tuple):
        errors.add("overlaps", f"{short(design.overlaps)} is not a sequence of Overlap")
        return
    if len(design.overlaps) > LIMITS["overlaps"]:
        errors.add("overlaps", f"{len(design.overlaps)} overlaps: at most {LIMITS['overlaps']} are allowed")
        return
    # A fraction of the panel length (the handle's reach and "the same crossing" scale with it).
    tol = design.handle_tolerance if _real(design.handle_tolerance) and design.handle_tolerance > 0 else 0.1
    # Handles in a grid of cells of size tol·L (per panel pair): the pair checks below
    # look only at neighbouring cells, so validation stays linear in the number of overlaps.
    cells: dict[tuple[str, str, int, int, int], list[int]] = {}
    seen: dict[tuple[Any, ...], int] = {}
    bound = LIMITS["coordinate_m"]
    for j, o in enumerate(design.overlaps):
        path = f"overlaps[{j}]"
        if not isinstance(o, Overlap):
            errors.add(path, f"{short(o)} is not an Overlap")
            continue
        ok = True
        for role in ("over", "under"):
            name = getattr(o, role)
            if not isinstance(name, str) or name not in names:
                errors.add(
                    f"{path}.{role}",
                    f"{short(name)} is not a panel name{_did_you_mean(name, names)} (panels: {short(', '.join(names))})",
                    name,
                )
                ok = False
        if ok and o.over == o.under:
            errors.add(f"{path}.under", f"{short(o.under)} is also 'over': an overlap needs two panels", o.under)
            ok = False
        if o.kind not in _KINDS:
            errors.add(f"{path}.kind", f"{short(o.kind)} is not one of {', '.join(_KINDS)}{_did_you_mean(o.kind, _KINDS)}", o.kind)
            ok = False
        pair = [usable.get(o.over), usable.get(o.under)] if ok else []
        longest = max((p.length for p in pair if p is not None), default=LIMITS["length_m"][1])
        ok &= _number(errors, f"{path}.offset", o.offset, 0.0, longest, "m")
        if ok and None not in pair:
            # The coupled points are d apart: at d ≤ (t_over + t_under)/2 the faces meet or
            # pass through each other at the connector, which no relaxation can undo.
            half = 0.5 * sum(p.thickness for p in pair if p is not None)
            if o.offset <= half:
                errors.add(
                    f"{path}.offset",
                    f"{o.offset:g} m is not more than the half-thicknesses of {short(o.over)} and "
                    f"{short(o.under)}, (t_over + t_under)/2 = {half:g} m: their faces would meet at the "
                    "connector; give a larger offset or thinner panels",
                    o.offset,
                )
                ok = False
        if not _vector(errors, f"{path}.handle", o.handle, 3, bound, "m"):
            continue
        if not ok or None in pair:
            continue
        h = np.asarray(o.handle, dtype=float)
        for p in pair:
            assert p is not None
            # Any curve of length L through both supports lies in this ellipsoid.
            reach = np.linalg.norm(h - p.start) + np.linalg.norm(h - p.end)
            if reach > p.length * (1 + 2 * tol):
                errors.add(
                    f"{path}.handle",
                    f"{list(o.handle)} is out of reach of panel {short(p.name)} "
                    f"(|h − start| + |h − end| = {reach:.3f} m > length {p.length} m)",
                    list(o.handle),
                )
                ok = False
        if not ok:
            continue
        exact = (o.over, o.under, *(round(float(v), 9) for v in h))
        if exact in seen:
            errors.add(path, f"duplicates overlaps[{seen[exact]}]")
            continue
        seen[exact] = j
        near = tol * min(p.length for p in pair if p is not None)
        c = np.floor(h / near).astype(np.int64)
        crossing = _same_crossing(design, cells, (o.under, o.over), c, h, near)
        if crossing is not None:
            errors.add(
                path,
                f"{o.under!r} > {o.over!r} at overlaps[{crossing}] and {o.over!r} > {o.under!r} at "
                f"overlaps[{j}] name the same crossing: one order per crossing",
            )
        cells.setdefault((o.over, o.under, int(c[0]), int(c[1]), int(c[2])), []).append(j)


def _same_crossing(
    design: Design,
    cells: dict[tuple[str, str, int, int, int], list[int]],
    pair: tuple[str, str],
    c: np.ndarray,
    h: np.ndarray,
    tol: float,
) -> int | None:
    """The first overlap of ``pair`` with a handle within ``tol`` of ``h`` (cells around c)."""
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                for i in cells.get((*pair, int(c[0] + dx), int(c[1] + dy), int(c[2] + dz)), ()):
                    if np.linalg.norm(h - np.asarray(design.overlaps[i].handle)) <= tol:
                        return i
    return None


def _check_material(m: Material, path: str, errors: _Errors) -> bool:
    ok = True
    lo, hi = LIMITS["E_Pa"]
    if _number(errors, f"{path}.E", m.E, 0.0, 1e300, "Pa"):
        if m.E < lo:
            errors.add(
                f"{path}.E",
                f"{m.E:g} Pa is not a structural material; E is in pascals (timber: 8.0e9, i.e. 8000 MPa)",
                m.E,
            )
            ok = False
        elif m.E > hi:
            errors.add(f"{path}.E", f"{m.E:g} Pa is stiffer than any material: at most {hi:g} Pa", m.E)
            ok = False
    else:
        ok = False
    if not _real(m.nu) or not (-1.0 < float(m.nu) < 0.5):
        bound = "must be > -1" if _real(m.nu) and m.nu <= -1.0 else "must be < 0.5"
        errors.add(f"{path}.nu", f"{short(m.nu)} is not allowed: {bound} (in (-1, 0.5))", m.nu)
        ok = False
    lo, hi = LIMITS["rho_kg_m3"]
    ok &= _number(errors, f"{path}.rho", m.rho, 0.0, hi, "kg/m³")
    lo, hi = LIMITS["strength_Pa"]
    for fld in ("f_m", "f_v"):
        ok &= _number(errors, f"{path}.{fld}", getattr(m, fld), 0.0, hi, "Pa")
    if m.torsion not in ("thin_strip", "saint_venant"):
        errors.add(
            f"{path}.torsion", f"{short(m.torsion)} is not one of thin_strip, saint_venant", m.torsion
        )
        ok = False
    return ok


def _check_finite(x: Any, errors: _Errors) -> None:
    stack: list[tuple[Any, str]] = [(x, "")]
    while stack:
        v, path = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            errors.add(path or "(root)", f"{v!r} is not allowed: numbers must be finite", v)
        elif isinstance(v, dict):
            stack.extend((w, f"{path}.{k}" if path else str(k)) for k, w in v.items())
        elif isinstance(v, list):
            stack.extend((w, f"{path}[{i}]") for i, w in enumerate(v))


def _json_path(parts: Sequence[Any]) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _check_schema(data: Any, errors: _Errors) -> None:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    found = sorted(
        validator.iter_errors(data), key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path)))
    )
    # A failed check of a container explains the checks below it: report the highest level per path.
    for e in found:
        path = _json_path(list(e.absolute_path)) or "(root)"
        if e.validator == "additionalProperties":
            allowed = sorted(e.schema.get("properties", {}))
            for extra in sorted(k for k in e.instance if k not in allowed):
                errors.add(
                    path,
                    f"unknown field {short(extra)}{_did_you_mean(extra, allowed)} (allowed: {', '.join(allowed)})",
                    extra,
                )
        elif e.validator == "required":
            for missing in [r for r in e.validator_value if r not in e.instance]:
                errors.add(path, f"missing required field {missing!r}", None)
        elif e.validator in ("exclusiveMinimum", "minimum", "exclusiveMaximum", "maximum"):
            op = {"exclusiveMinimum": ">", "minimum": "≥", "exclusiveMaximum": "<", "maximum": "≤"}[e.validator]
            errors.add(path, f"{short(e.instance)} is not allowed: must be {op} {e.validator_value}", e.instance)
        elif e.validator == "enum":
            choices = list(map(str, e.validator_value))
            errors.add(
                path,
                f"{short(e.instance)} is not one of {', '.join(choices)}{_did_you_mean(e.instance, choices)}",
                e.instance,
            )
        elif e.validator in ("minItems", "maxItems") and e.schema.get("minItems") == e.schema.get("maxItems"):
            errors.add(path, f"{short(e.instance)} must have exactly {e.schema['minItems']} numbers", e.instance)
        elif e.validator == "maxItems":
            errors.add(path, f"{len(e.instance)} items: at most {e.validator_value} are allowed", None)
        elif e.validator == "maxLength":
            errors.add(path, f"{short(e.instance)} is too long: at most {e.validator_value} characters", e.instance)
        elif e.validator == "type":
            errors.add(path, f"{short(e.instance)} is not of type {e.validator_value!r}", e.instance)
        elif e.validator == "minItems" and e.validator_value == 1:
            errors.add(path, f"{short(e.instance)} should be non-empty", e.instance)
        else:
            errors.add(path, f"{short(e.instance)}: {e.validator} {short(e.validator_value)} not met", e.instance)
