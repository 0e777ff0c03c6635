"""The axes of a sweep and the variants they span.

Crossing orders are strings with one character per chosen overlap: ``0`` keeps the
base design's over/under, ``1`` swaps it. Families pick orders by their meaning
(alternating along every panel; one panel over everywhere; a pile of panels), and a
symmetry of the layout's plan (rotations, and reflections for ``mirror``) folds the
orders it maps onto each other into one, the smallest string of each class.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DesignError
from . import paths

# A symmetry maps panel k to perm[k] and overlap j to omap[j].
Symmetry = tuple[tuple[int, ...], tuple[int, ...], bool]  # (perm, omap, proper)


@dataclass
class Axis:
    """One axis: its column names and, per point, the values of those columns plus the
    edits that make the point's design from the base."""

    name: str
    columns: list[str]
    points: list[dict[str, Any]]  # column → value
    kind: str  # "crossings" or "param"
    # param axes: column → concrete locations in the design dict
    targets: dict[str, list[paths.Concrete]] = field(default_factory=dict)
    overlaps: list[int] = field(default_factory=list)  # crossings axes: which overlaps


# -- crossing orders ------------------------------------------------------------------------


def _panel_names(design: dict[str, Any]) -> list[str]:
    return [p["name"] for p in design["panels"]]


def _over_under(design: dict[str, Any], chosen: list[int], order: str) -> list[tuple[str, str]]:
    out = [(o["over"], o["under"]) for o in design["overlaps"]]
    for bit, j in zip(order, chosen, strict=True):
        if bit == "1":
            out[j] = (out[j][1], out[j][0])
    return out


def apply_order(design: dict[str, Any], chosen: list[int], order: str) -> None:
    for j, (over, under) in enumerate(_over_under(design, chosen, order)):
        design["overlaps"][j]["over"], design["overlaps"][j]["under"] = over, under


def order_label(design: dict[str, Any], chosen: list[int], order: str) -> str:
    """``P1>P2 P3>P2 …`` for the chosen overlaps: who is over whom."""
    pairs = _over_under(design, chosen, order)
    return " ".join(f"{pairs[j][0]}>{pairs[j][1]}" for j in chosen)


def _along(design: dict[str, Any], panel: str) -> list[int]:
    """The overlaps on a panel in order from its start (handles projected on the chord)."""
    p = next(p for p in design["panels"] if p["name"] == panel)
    a, b = np.asarray(p["start"], float), np.asarray(p["end"], float)
    chord = (b - a) / np.linalg.norm(b - a)
    on = [j for j, o in enumerate(design["overlaps"]) if panel in (o["over"], o["under"])]
    return sorted(on, key=lambda j: float((np.asarray(design["overlaps"][j]["handle"], float) - a) @ chord))


def _is_alternating(design: dict[str, Any], chosen: list[int], order: str) -> bool:
    pairs = _over_under(design, chosen, order)
    for name in _panel_names(design):
        seq = [pairs[j][0] == name for j in _along(design, name)]
        if any(s == t for s, t in zip(seq, seq[1:], strict=False)):
            return False
    return True


def _is_layered(design: dict[str, Any], chosen: list[int], order: str) -> bool:
    """No cycle in 'is over': the panels can be piled up one on another."""
    pairs = _over_under(design, chosen, order)
    names = _panel_names(design)
    below: dict[str, set[str]] = {n: set() for n in names}
    for over, under in pairs:
        below[over].add(under)
    state: dict[str, int] = {}

    def cyclic(n: str) -> bool:
        state[n] = 1
        for m in below[n]:
            if state.get(m) == 1 or (m not in state and cyclic(m)):
                return True
        state[n] = 2
        return False

    return not any(n not in state and cyclic(n) for n in names)


def _one_way(design: dict[str, Any], chosen: list[int], order: str) -> bool:
    """The earlier panel of the design's list over at every chosen crossing, or the later one."""
    pairs = _over_under(design, chosen, order)
    rank = {n: k for k, n in enumerate(_panel_names(design))}
    first = [rank[pairs[j][0]] < rank[pairs[j][1]] for j in chosen]
    return all(first) or not any(first)


def plan_symmetries(design: dict[str, Any], proper_only: bool) -> list[Symmetry]:
    """Isometries of the plan (x, y) that map the supports' segments onto each other and
    the overlaps' handles onto handles of the same pair of panels."""
    seg = [(np.asarray(p["start"], float)[:2], np.asarray(p["end"], float)[:2]) for p in design["panels"]]
    heights = [(p["start"][2], p["end"][2]) for p in design["panels"]]
    handles = [np.asarray(o["handle"], float) for o in design["overlaps"]]
    names = _panel_names(design)
    scale = max(float(np.linalg.norm(b - a)) for a, b in seg)
    tol = 1e-3 * scale
    out: list[Symmetry] = []
    a0, b0 = seg[0]
    for a, b in seg:
        for src, dst in (((a0, b0), (a, b)), ((a0, b0), (b, a))):
            for proper in (True, False) if not proper_only else (True,):
                R = _isometry(src, dst, proper)
                if R is None:
                    continue
                M, t = R

                def f(p: np.ndarray, M: np.ndarray = M, t: np.ndarray = t) -> np.ndarray:
                    return np.asarray(M @ p + t)

                perm = []
                for k, (s, e) in enumerate(seg):
                    fs, fe = f(s), f(e)
                    hit = [
                        m
                        for m, (s2, e2) in enumerate(seg)
                        if (
                            (np.linalg.norm(fs - s2) < tol and np.linalg.norm(fe - e2) < tol)
                            or (np.linalg.norm(fs - e2) < tol and np.linalg.norm(fe - s2) < tol)
                        )
                        and sorted(heights[m]) == sorted(heights[k])
                        and _same_panel(design["panels"][k], design["panels"][m])
                    ]
                    if not hit:
                        break
                    perm.append(hit[0])
                if len(perm) != len(seg) or len(set(perm)) != len(perm):
                    continue
                omap = []
                for o, h in zip(design["overlaps"], handles, strict=True):
                    fh = np.concatenate([f(h[:2]), h[2:]])
                    pair = {names[perm[names.index(o["over"])]], names[perm[names.index(o["under"])]]}
                    hit = [
                        i
                        for i, (o2, h2) in enumerate(zip(design["overlaps"], handles, strict=True))
                        if np.linalg.norm(fh - h2) < 10 * tol and {o2["over"], o2["under"]} == pair
                    ]
                    if not hit:
                        break
                    omap.append(hit[0])
                if len(omap) == len(handles):
                    sym = (tuple(perm), tuple(omap), proper)
                    if sym not in out:
                        out.append(sym)
    return out


def _same_panel(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Equal sections, lengths, resolution, material and end twists (in either order):
    a symmetry of the plan is a symmetry of the structure only between equal panels."""
    keys = ("length", "width", "thickness", "edges")
    return (
        all(a[k] == b[k] for k in keys)
        and a.get("material") == b.get("material")
        and sorted(a["twist_deg"]) == sorted(b["twist_deg"])
    )


def _isometry(
    src: tuple[np.ndarray, np.ndarray], dst: tuple[np.ndarray, np.ndarray], proper: bool
) -> tuple[np.ndarray, np.ndarray] | None:
    """The plane isometry (rotation, or reflection when not proper) taking segment src to dst."""
    u, v = src[1] - src[0], dst[1] - dst[0]
    if abs(np.linalg.norm(u) - np.linalg.norm(v)) > 1e-3 * np.linalg.norm(u):  # files round to mm
        return None
    au, av = math.atan2(u[1], u[0]), math.atan2(v[1], v[0])
    if proper:
        c, s = math.cos(av - au), math.sin(av - au)
        M = np.array([[c, -s], [s, c]])
    else:
        # Reflect across the line at angle (au + av)/2 ... composed so that u ↦ v.
        phi = au + av
        M = np.array([[math.cos(phi), math.sin(phi)], [math.sin(phi), -math.cos(phi)]])
    t = dst[0] - M @ src[0]
    return M, t


def _image(design: dict[str, Any], chosen: list[int], order: str, sym: Symmetry) -> str | None:
    """The order that the symmetry maps ``order`` to, or None if it moves a fixed crossing."""
    perm, omap, _ = sym
    names = _panel_names(design)
    pairs = _over_under(design, chosen, order)
    mapped = list(pairs)
    for j, (over, under) in enumerate(pairs):
        mapped[omap[j]] = (names[perm[names.index(over)]], names[perm[names.index(under)]])
    base = [(o["over"], o["under"]) for o in design["overlaps"]]
    bits = []
    for j in range(len(base)):
        flipped = mapped[j] != base[j]
        if j not in chosen:
            if flipped:
                return None
            continue
        bits.append((j, "1" if flipped else "0"))
    return "".join(b for _, b in sorted(bits, key=lambda t: chosen.index(t[0])))


def crossing_orders(
    design: dict[str, Any], spec: dict[str, Any], where: str
) -> tuple[list[int], list[str], dict[str, int]]:
    """The chosen overlaps, the orders of the axis (after folding), and for each kept
    order how many orders it stands for."""
    n = len(design["overlaps"])
    if n == 0:
        raise DesignError(where, "the base design has no overlaps: there is no crossing order to vary")
    chosen_spec = spec.get("overlaps", "all")
    chosen = list(range(n)) if chosen_spec == "all" else list(chosen_spec)
    for j in chosen:
        if not 0 <= j < n:
            raise DesignError(
                f"{where}.overlaps", f"{j} is not an overlap index (the base has {n}: 0..{n - 1})", j
            )
    k = len(chosen)
    if k > 20:
        raise DesignError(f"{where}.overlaps", f"{k} overlaps give 2^{k} orders; choose at most 20", k)
    every = ["".join(bits) for bits in itertools.product("01", repeat=k)]
    family = spec.get("orders", "all")
    if isinstance(family, list):
        for s in family:
            if len(s) != k:
                raise DesignError(
                    f"{where}.orders",
                    f"{s!r} has {len(s)} characters; it needs one per chosen overlap ({k})",
                    s,
                )
        orders = list(dict.fromkeys(family))
    elif family == "all":
        orders = every
    else:
        test = {"alternating": _is_alternating, "layered": _is_layered, "one_way": _one_way}[family]
        orders = [s for s in every if test(design, chosen, s)]
        if not orders:
            raise DesignError(
                f"{where}.orders", f"no order of the chosen overlaps is {family.replace('_', ' ')}", family
            )
    fold = spec.get("fold", "none")
    weight = {s: 1 for s in orders}
    if fold != "none":
        syms = plan_symmetries(design, proper_only=fold == "rotation")
        kept: dict[str, int] = {}
        seen: set[str] = set()
        for s in orders:
            if s in seen:
                continue
            orbit = {s}
            frontier = [s]
            while frontier:
                cur = frontier.pop()
                for sym in syms:
                    img = _image(design, chosen, cur, sym)
                    if img is not None and img not in orbit:
                        orbit.add(img)
                        frontier.append(img)
            members = [t for t in orders if t in orbit]
            seen |= orbit
            kept[min(members)] = len(members)
        orders = [s for s in orders if s in kept]
        weight = kept
    return chosen, orders, weight


# -- numeric axes -----------------------------------------------------------------------


def _range_values(r: dict[str, Any], where: str) -> list[float]:
    start, stop = float(r["start"]), float(r["stop"])
    if ("num" in r) == ("step" in r):
        raise DesignError(where, "needs exactly one of 'num' (evenly spaced values) or 'step'", r)
    if "num" in r:
        return [float(v) for v in np.linspace(start, stop, int(r["num"]))]
    step = float(r["step"])
    if stop < start:
        raise DesignError(f"{where}.stop", f"{stop} is below start {start}; a step counts up", stop)
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > 100000:
        raise DesignError(f"{where}.step", f"{step} makes {count} values; use fewer", step)
    return [start + i * step for i in range(count)]


def _sample(s: dict[str, Any], where: str) -> tuple[list[str], list[dict[str, Any]]]:
    cols = list(s["params"])
    lo = np.array([float(s["params"][c][0]) for c in cols])
    hi = np.array([float(s["params"][c][1]) for c in cols])
    for c, a, b in zip(cols, lo, hi, strict=True):
        if not a <= b:
            raise DesignError(f"{where}.params.{c}", f"[{a}, {b}] is not [low, high] with low ≤ high", [a, b])
    n = int(s["n"])
    rng = np.random.default_rng(s.get("seed", 0))
    if s.get("method", "latin_hypercube") == "latin_hypercube":
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=len(cols), seed=rng).random(n)
    else:
        unit = rng.random((n, len(cols)))
    pts = lo + unit * (hi - lo)
    return cols, [{c: float(v) for c, v in zip(cols, row, strict=True)} for row in pts]


def build_axes(base: dict[str, Any], specs: list[dict[str, Any]]) -> list[Axis]:
    axes: list[Axis] = []
    used: set[str] = set()
    for i, a in enumerate(specs):
        where = f"axes[{i}]"
        if "crossings" in a:
            chosen, orders, weight = crossing_orders(base, a["crossings"], f"{where}.crossings")
            name = a.get("name", "order")
            cols = [name, f"{name}_label", f"{name}_multiplicity"]
            pts = [{cols[0]: s, cols[1]: order_label(base, chosen, s), cols[2]: weight[s]} for s in orders]
            axis = Axis(name, cols, pts, "crossings", overlaps=chosen)
        elif "sample" in a:
            cols, pts = _sample(a["sample"], f"{where}.sample")
            targets = {c: paths.resolve(c, base, f"{where}.sample.params") for c in cols}
            axis = Axis(a.get("name", "sample"), cols, pts, "param", targets)
        else:
            col = a["param"]
            values = (
                [float(v) for v in a["values"]]
                if "values" in a
                else _range_values(a["range"], f"{where}.range")
            )
            targets = {col: paths.resolve(col, base, f"{where}.param")}
            axis = Axis(a.get("name", col), [col], [{col: v} for v in values], "param", targets)
        clash = used & set(axis.columns)
        if clash:
            raise DesignError(
                where, f"column {sorted(clash)[0]!r} is already set by an earlier axis", sorted(clash)[0]
            )
        if axis.kind == "crossings" and any(ax.kind == "crossings" for ax in axes):
            raise DesignError(where, "only one crossings axis per sweep (choose its overlaps instead)")
        used |= set(axis.columns)
        axes.append(axis)
    return axes


def combine(axes: list[Axis], how: Any) -> list[list[int]]:
    """Index tuples into each axis' points: the product, or a seeded sample of it."""
    sizes = [len(a.points) for a in axes]
    total = math.prod(sizes)
    if how in (None, "product"):
        if total > 1_000_000:
            raise DesignError(
                "combine", f'the product has {total} variants; sample it ({{"sample": N}})', total
            )
        return [list(t) for t in itertools.product(*(range(s) for s in sizes))]
    n = int(how["sample"])
    rng = np.random.default_rng(how.get("seed", 0))
    if n >= total:
        return [list(t) for t in itertools.product(*(range(s) for s in sizes))]
    flat = sorted(int(v) for v in rng.choice(total, size=n, replace=False))
    return [[int(i) for i in np.unravel_index(f, sizes)] for f in flat]


def variant_design(
    base: dict[str, Any], axes: list[Axis], point: list[int]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The design dict of one point of the axes, and its column values."""
    d = copy.deepcopy(base)
    cols: dict[str, Any] = {}
    for axis, i in zip(axes, point, strict=True):
        values = axis.points[i]
        cols.update(values)
        if axis.kind == "crossings":
            apply_order(d, axis.overlaps, values[axis.columns[0]])
        else:
            for col, locs in axis.targets.items():
                for at in locs:
                    paths.assign(d, at, values[col])
    return d, cols
