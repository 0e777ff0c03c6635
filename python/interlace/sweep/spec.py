"""The sweep file: a base design and its axes, validated like a design file.

Every problem raises one :class:`interlace.DesignError` naming the path in the sweep
file and the value; a misspelt key comes with the nearest allowed one.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from ..design import LIMITS, Design, _check_finite, _Errors, _json_path, parse_json, read_text_bounded
from ..design import from_dict as design_from_dict
from ..design import load as load_design
from ..errors import DesignError
from .axes import Axis, build_axes, combine, variant_design

DEFAULT_TIMEOUT = 900.0  # s per variant


@cache
def schema() -> dict[str, Any]:
    """The JSON Schema of sweep files."""
    text = resources.files("interlace.sweep").joinpath("sweep.schema.json").read_text("utf-8")
    return json.loads(text)  # type: ignore[no-any-return]


@dataclass
class Variant:
    index: int
    key: str  # hash of what is solved: the design and the run settings
    columns: dict[str, Any]  # the axes' values
    design: dict[str, Any] | None  # None when the point's design is invalid
    error: str | None = None  # the design error of an invalid point
    rod_key: str = ""  # hash of what Stages I and II depend on (warm starts)


@dataclass
class Spec:
    name: str
    base: dict[str, Any]
    axes: list[Axis]
    variants: list[Variant]
    settings: dict[str, Any]  # shell, ipopt, stages: the same for every variant
    objective: dict[str, Any] = field(default_factory=lambda: {"column": "max_bending_utilisation"})
    warm_start: bool = True
    timeout: float = DEFAULT_TIMEOUT
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def parameter_columns(self) -> list[str]:
        return [c for a in self.axes if a.kind == "param" for c in a.columns]

    @property
    def order_column(self) -> str | None:
        return next((a.columns[0] for a in self.axes if a.kind == "crossings"), None)


def digest(obj: Any) -> str:
    """A stable hash of JSON data (keys sorted, floats as Python writes them)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def rod_key(design: dict[str, Any], settings: dict[str, Any]) -> str:
    """What Stages I and II depend on: the panels, material, gravity, IPOPT options."""
    return digest(
        {
            "panels": design["panels"],
            "material": design["material"],
            "gravity": design.get("gravity", False),
            "ipopt": settings.get("ipopt", {}),
        }
    )


# -- validation -----------------------------------------------------------------------


def _unknown_keys(node: Any, sub: dict[str, Any], path: str) -> None:
    """Unknown keys anywhere the schema closes an object, with the nearest allowed key."""
    root = schema()
    if "$ref" in sub:
        sub = root["$defs"][sub["$ref"].rsplit("/", 1)[1]]
    if isinstance(node, dict) and sub.get("additionalProperties") is False and "properties" in sub:
        allowed = list(sub["properties"])
        for key in node:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise DesignError(
                    path or "(root)", f"unknown field {key!r} ({hint}allowed: {', '.join(allowed)})", key
                )
        for key, value in node.items():
            _unknown_keys(value, sub["properties"][key], f"{path}.{key}" if path else key)
    elif isinstance(node, dict):
        for option in sub.get("oneOf", []):
            if option.get("type") == "object" and "properties" in option:
                _unknown_keys(node, option, path)
    elif isinstance(node, list) and "items" in sub:
        for i, item in enumerate(node):
            _unknown_keys(item, sub["items"], f"{path}[{i}]")


def _check_schema(data: Any) -> None:
    import jsonschema

    if not isinstance(data, dict):
        raise DesignError("(root)", f"a sweep file is a JSON object, not {type(data).__name__}", None)
    problems = _Errors()
    _check_finite(data, problems)  # a dict from Python may hold nan or inf
    problems.raise_if_any()
    _unknown_keys(data, schema(), "")
    validator = jsonschema.Draft202012Validator(schema())
    errors = list(validator.iter_errors(data))
    if not errors:
        return
    e = jsonschema.exceptions.best_match(errors)
    # Inside a oneOf the deepest error says most (e.g. a range without num or step).
    while e.context:
        e = max(e.context, key=lambda c: len(c.absolute_path))
    path = _json_path(e.absolute_path) or "(root)"
    if e.validator == "required":
        missing = [r for r in e.validator_value if r not in e.instance]
        raise DesignError(path, f"missing required field {missing[0]!r}", None)
    if e.validator == "enum":
        raise DesignError(
            path, f"{e.instance!r} is not one of {', '.join(map(str, e.validator_value))}", e.instance
        )
    if e.validator in ("exclusiveMinimum", "minimum", "exclusiveMaximum", "maximum"):
        op = {"exclusiveMinimum": ">", "minimum": "≥", "exclusiveMaximum": "<", "maximum": "≤"}[e.validator]
        raise DesignError(
            path, f"{e.instance!r} is not allowed: must be {op} {e.validator_value}", e.instance
        )
    if e.validator == "oneOf" and path.startswith("axes[") and path.count(".") == 0:
        raise DesignError(
            path,
            "an axis needs exactly one of: crossings, param with values, param with range, sample",
            e.instance,
        )
    raise DesignError(path, e.message, e.instance)


def _base(data: dict[str, Any], base_dir: Path) -> Design:
    b = data["base"]
    try:
        if isinstance(b, str):
            return load_design(base_dir / b)
        return design_from_dict(b)
    except DesignError as e:
        raise DesignError(
            f"base: {e.path}" if e.path else "base", str(e).split(": ", 1)[-1], e.value
        ) from None


def from_dict(data: Any, base_dir: str | Path = ".") -> Spec:
    """Builds a validated sweep from parsed JSON; file paths are relative to ``base_dir``."""
    _check_schema(data)
    design = _base(data, Path(base_dir))
    if "edges" in data:
        design = design.with_edges(int(data["edges"]))
    base = design.to_dict()
    settings: dict[str, Any] = {"stages": ["I", "II", "III"], "ipopt": dict(data.get("ipopt", {}))}
    if "shell" in data:
        settings["shell"] = data["shell"]
    axes = build_axes(base, data["axes"])
    variants: list[Variant] = []
    seen: dict[str, int] = {}
    for point in combine(axes, data.get("combine", "product")):
        d, cols = variant_design(base, axes, point)
        try:
            d = design_from_dict(d).to_dict()
            error = None
        except DesignError as e:
            error = f"DesignError: {e}"
        key = digest({"design": d, "settings": settings})
        if key in seen:  # two points that are one design (e.g. a repeated value): solved once
            continue
        seen[key] = len(variants)
        variants.append(
            Variant(
                len(variants),
                key,
                cols,
                None if error else d,
                error,
                rod_key(d, settings) if error is None else "",
            )
        )
    objective = dict(data.get("objective", {"column": "max_bending_utilisation"}))
    raw = dict(data, base=base)
    return Spec(
        name=str(data.get("name", design.name or "sweep")),
        base=base,
        axes=axes,
        variants=variants,
        settings=settings,
        objective=objective,
        warm_start=bool(data.get("warm_start", True)),
        timeout=float(data.get("timeout", DEFAULT_TIMEOUT)),
        raw=raw,
    )


def load(path: str | Path) -> Spec:
    """Reads and validates a sweep file."""
    p = Path(path)
    # A design file's limits: a regular file of at most 10 MB, strict JSON (no NaN, which
    # ended the run as an internal error), numbers of at most 40 characters.
    text = read_text_bounded(p, LIMITS["file_bytes"])
    return from_dict(parse_json(text, str(p)), p.parent)
