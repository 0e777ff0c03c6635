"""``interlace sweep report DIR``: ranking, plots and a gallery from a stored sweep.

Reads ``DIR/table.parquet`` and ``DIR/sweep.json`` only (and the best variants'
``result.json`` for the gallery); nothing is solved. Writes ``DIR/report/``:
``ranking.md``, ``objective_vs_<parameter>.png`` per parameter axis,
``utilisation_by_order.png`` when the crossing order varies, and ``gallery/`` with a
small render of each of the best N variants.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import DesignError
from ..result import write_atomic

if TYPE_CHECKING:
    import pandas as pd

GALLERY_SIZE = (4.0, 3.0)  # in
GALLERY_DPI = 80


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "param"


def load(directory: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    import pandas as pd

    table, spec = directory / "table.parquet", directory / "sweep.json"
    if not table.is_file() or not spec.is_file():
        raise DesignError(
            str(directory),
            "is not a sweep folder (no table.parquet / sweep.json); run `interlace sweep SPEC --out DIR` first",
        )
    return pd.read_parquet(table), json.loads(spec.read_text(encoding="utf-8"))


def _axes_columns(raw: dict[str, Any]) -> tuple[list[str], str | None]:
    params: list[str] = []
    order = None
    for a in raw["axes"]:
        if "crossings" in a:
            order = a.get("name", "order")
        elif "sample" in a:
            params += list(a["sample"]["params"])
        else:
            params.append(a["param"])
    return params, order


def ranked(df: pd.DataFrame, objective: dict[str, Any]) -> pd.DataFrame:
    """The ok variants, best first (ties broken by variant number)."""
    col = objective["column"]
    if col not in df.columns:
        raise DesignError(
            "objective.column", f"{col!r} is not a column of the table ({', '.join(df.columns)})", col
        )
    ok = df[df["status"] == "ok"]
    return ok.sort_values(
        [col, "variant"], ascending=[not objective.get("maximize", False), True], kind="stable"
    )


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def markdown(df: pd.DataFrame, raw: dict[str, Any], best: int) -> str:
    params, order = _axes_columns(raw)
    objective = raw.get("objective", {"column": "max_bending_utilisation"})
    rank = ranked(df, objective)
    shown = ["variant", *([order, f"{order}_label"] if order else []), *params]
    outputs = [
        "max_bending_utilisation",
        "max_torsion_utilisation",
        "energy_III",
        "apex",
        "min_clearance",
        "shell_ran",
        "order_ok",
    ]
    head = [objective["column"]] + [c for c in outputs if c != objective["column"]]
    cols = shown + head
    failed = df[df["status"] != "ok"]
    lines = [
        f"# Sweep {raw.get('name', '')}".rstrip(),
        "",
        f"{len(df)} variants stored: {int((df['status'] == 'ok').sum())} ok, {len(failed)} failed or timed out. "
        f"Ranked by `{objective['column']}` ({'highest' if objective.get('maximize') else 'lowest'} first).",
        "",
        "| rank | " + " | ".join(cols) + " |",
        "|" + "---|" * (len(cols) + 1),
    ]
    for i, (_, r) in enumerate(rank.head(best).iterrows(), 1):
        lines.append(f"| {i} | " + " | ".join(_fmt(r[c]).replace("|", "\\|") for c in cols) + " |")
    if len(failed):
        lines += ["", "## Failed", "", "| variant | status | error |", "|---|---|---|"]
        for _, r in failed.iterrows():
            err = str(r["error"]).replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {r['variant']} | {r['status']} | {err} |")
    return "\n".join(lines) + "\n"


def _objective_plots(df: pd.DataFrame, raw: dict[str, Any], out: Path) -> list[Path]:
    from matplotlib.figure import Figure

    params, order = _axes_columns(raw)
    col = raw.get("objective", {"column": "max_bending_utilisation"})["column"]
    ok = df[df["status"] == "ok"]
    written = []
    for p in params:
        fig = Figure(figsize=(5.5, 4.0), dpi=110)
        ax = fig.add_subplot()
        if order and ok[order].nunique() <= 12:
            for o, grp in ok.groupby(order):
                g = grp.sort_values(p)
                ax.plot(g[p], g[col], marker="o", lw=1, label=str(o))
            ax.legend(title="order", fontsize=7)
        else:
            ax.scatter(ok[p], ok[col], s=12)
        ax.set_xlabel(p)
        ax.set_ylabel(col)
        ax.grid(alpha=0.3)
        path = out / f"objective_vs_{_slug(p)}.png"
        fig.savefig(path, bbox_inches="tight")
        written.append(path)
    if order:
        fig = Figure(figsize=(max(5.5, 0.5 * ok[order].nunique()), 4.0), dpi=110)
        ax = fig.add_subplot()
        groups = sorted(ok[order].unique())
        data = [ok[ok[order] == g]["max_bending_utilisation"].to_numpy() for g in groups]
        if groups:
            ax.boxplot(data, tick_labels=[str(g) for g in groups])
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("crossing order (0 = base, 1 = swapped)")
        ax.set_ylabel("max bending utilisation (–)")
        ax.grid(alpha=0.3, axis="y")
        path = out / "utilisation_by_order.png"
        fig.savefig(path, bbox_inches="tight")
        written.append(path)
    return written


def _gallery(rank: pd.DataFrame, directory: Path, out: Path, best: int) -> list[Path]:
    from .. import plots
    from ..result import Result

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for i, (_, r) in enumerate(rank.head(best).iterrows(), 1):
        path = directory / "variants" / str(r["key"]) / "result.json"
        if not path.is_file():
            continue
        result = Result.load(path)
        scene, caption = plots.final_scene(result)
        fig = plots.render(result, scene, plots._limits([scene]), "final", f"#{i}, variant {r['variant']}")
        fig.set_size_inches(*GALLERY_SIZE)
        # The full-size render's captions (title first), scaled to the thumbnail.
        for j, t in enumerate(fig.texts):
            t.set_fontsize(8 if j == 0 else 6)
            if j:
                t.set_y(0.88)
        target = out / f"{i:02d}_variant_{r['variant']}.png"
        fig.savefig(target, dpi=GALLERY_DPI)
        written.append(target)
    return written


def write(directory: str | Path, best: int = 6) -> Path:
    """Writes ``DIR/report/``; returns the ranking's path."""
    directory = Path(directory)
    df, raw = load(directory)
    out = directory / "report"
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(df, raw, best)
    figures = _objective_plots(df, raw, out)
    gallery = _gallery(
        ranked(df, raw.get("objective", {"column": "max_bending_utilisation"})),
        directory,
        out / "gallery",
        best,
    )
    if figures or gallery:
        text += "\n## Figures\n\n" + "".join(
            f"![{p.stem}]({p.relative_to(out)})\n" for p in [*figures, *gallery]
        )
    write_atomic(out / "ranking.md", text)
    return out / "ranking.md"
