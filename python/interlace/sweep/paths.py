"""Numeric design fields by path: ``panels[*].twist_deg[1]``, ``overlaps[2].offset``,
``panels[P1].length``, ``material.E``.

A path is resolved against a design's dict (:meth:`interlace.Design.to_dict`): ``[*]``
selects every item of a list, ``[3]`` one by index, ``[P1]`` the item whose ``name`` is
P1. A path that does not lead to numbers is an error naming the path and suggesting the
field names that do exist.
"""

from __future__ import annotations

import difflib
import re
from typing import Any

from ..errors import DesignError

Token = str | int  # a dict key, a list index; "*" for every item
Concrete = tuple[str | int, ...]

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[([^\]]*)\]")

# Fields a sweep may set although the base design leaves them at their defaults.
_MATERIAL_FIELDS = ("E", "nu", "rho", "f_m", "f_v")


def parse(path: str, where: str) -> list[Token | tuple[str]]:
    """Splits a path into keys, indices, ``"*"`` and ``("name",)`` selectors."""
    out: list[Token | tuple[str]] = []
    pos = 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if not m or (pos == 0 and path.startswith(".")):
            raise DesignError(
                where, f"{path!r} is not a field path (e.g. panels[*].twist_deg[1], material.E)", path
            )
        key, sel = m.group(1), m.group(2)
        if key is not None:
            out.append(key)
        elif sel == "*":
            out.append("*")
        elif re.fullmatch(r"-?\d+", sel.strip()):
            out.append(int(sel))
        elif sel.strip():
            out.append((sel.strip(),))
        else:
            raise DesignError(where, f"{path!r} has an empty [] selector", path)
        pos = m.end()
    if not out or not isinstance(out[0], str):
        raise DesignError(where, f"{path!r} must start with a field name", path)
    return out


def _suggest(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"(fields here: {', '.join(sorted(options))}){hint}"


def resolve(path: str, design: dict[str, Any], where: str) -> list[Concrete]:
    """Every concrete location ``path`` names in ``design``; each must hold a number."""
    tokens = parse(path, where)
    found: list[Concrete] = []

    def walk(node: Any, rest: list[Token | tuple[str]], at: Concrete, shown: str) -> None:
        if not rest:
            if isinstance(node, bool) or not isinstance(node, (int, float)):
                raise DesignError(where, f"{path!r}: {shown} is {node!r}, not a number", path)
            found.append(at)
            return
        tok, tail = rest[0], rest[1:]
        if isinstance(tok, str) and tok != "*":
            if not isinstance(node, dict):
                raise DesignError(
                    where,
                    f"{path!r}: {shown or '(root)'} is a list; select an item first ([0], [*] or [name])",
                    path,
                )
            if tok not in node:
                options = list(node)
                if at == ("material",) or (len(at) == 3 and at[0] == "panels" and at[2] == "material"):
                    options = sorted(set(options) | set(_MATERIAL_FIELDS))
                if len(at) == 2 and at[0] == "panels":  # a panel inherits the design's material
                    options = sorted(set(options) | {"material"})
                if tok == "material":
                    node = dict(node, material=dict(design.get("material", {})))
                elif tok in options:  # a material field left at its default
                    node = dict(node, **{tok: 0.0})
                else:
                    raise DesignError(
                        where,
                        f"{path!r}: no field {tok!r} in {shown or 'the design'} {_suggest(tok, options)}",
                        path,
                    )
            walk(node[tok], tail, (*at, tok), f"{shown}.{tok}" if shown else tok)
            return
        if not isinstance(node, list):
            raise DesignError(where, f"{path!r}: {shown} is not a list", path)
        if tok == "*":
            idx = list(range(len(node)))
        elif isinstance(tok, int):
            if not -len(node) <= tok < len(node):
                raise DesignError(where, f"{path!r}: {shown} has {len(node)} items, no [{tok}]", path)
            idx = [tok % len(node)]
        else:
            name = tok[0]
            names = [item.get("name") for item in node if isinstance(item, dict)]
            if name not in names:
                raise DesignError(
                    where,
                    f"{path!r}: no item named {name!r} in {shown} (names: {', '.join(map(str, names))})",
                    path,
                )
            idx = [names.index(name)]
        for i in idx:
            walk(node[i], tail, (*at, i), f"{shown}[{i}]")

    walk(design, tokens, (), "")
    return found


def assign(design: dict[str, Any], at: Concrete, value: float) -> None:
    """Sets one concrete location (creating a panel's material override if needed)."""
    node: Any = design
    for tok in at[:-1]:
        if isinstance(tok, str) and tok not in node:
            node[tok] = {}
        node = node[tok]
    node[at[-1]] = float(value)
