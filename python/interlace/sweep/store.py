"""The result store: one folder per variant, keyed by the hash of what it solves.

``DIR/variants/<key>/`` holds ``design.json``, ``summary.json`` and, when the solve
succeeded, ``result.json``. A folder is written under a temporary name and renamed
into place when complete, so a folder that exists is a finished variant and a killed
sweep leaves only temporary folders (removed by the next run). The table
(``DIR/table.parquet`` and ``DIR/table.csv``) is rewritten atomically from the
summaries.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..result import Result, write_atomic

if TYPE_CHECKING:
    import pandas as pd

# The outputs of a variant and the table's type for each.
OUTPUT_TYPES = {
    "status": "string",
    "error": "string",
    "stage": "string",
    "energy_I": "float64",
    "energy_II": "float64",
    "energy_III": "float64",
    "apex": "float64",
    "max_bending_utilisation": "float64",
    "max_torsion_utilisation": "float64",
    "min_clearance": "float64",
    "shell_ran": "boolean",
    "intersections": "Int64",
    "order_ok": "boolean",
    "seconds": "float64",
    "warm_start": "boolean",
    "worker": "string",
}
OUTPUT_COLUMNS = list(OUTPUT_TYPES)

# Columns that say how and where a variant ran, not what it is: they differ between
# runs of the same sweep.
RUN_COLUMNS = ("seconds", "warm_start", "worker")


def variant_dir(out: Path, key: str) -> Path:
    return out / "variants" / key


def _clean(obj: Any) -> Any:
    """JSON has no NaN: write it as null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def write_variant(
    out: Path, key: str, row: dict[str, Any], result: Result | None, design: dict[str, Any] | None
) -> bool:
    """Stores a finished variant; False if another run stored it first (it is kept)."""
    final = variant_dir(out, key)
    if final.exists():
        return False
    staging = out / "variants" / f".staging-{key}-{uuid.uuid4().hex[:8]}"
    staging.mkdir(parents=True)
    try:
        if design is not None:
            (staging / "design.json").write_text(json.dumps(design, indent=1), encoding="utf-8")
        if result is not None:
            # Result.save indents, which takes Python's slow JSON encoder: 40 % of a
            # warm-started variant at 60 edges. The compact file loads the same.
            (staging / "result.json").write_text(json.dumps(result.to_dict()), encoding="utf-8")
        (staging / "summary.json").write_text(json.dumps(_clean(row), indent=1), encoding="utf-8")
        try:
            os.rename(staging, final)
        except OSError:  # stored meanwhile by a twin of this task: keep that one
            shutil.rmtree(staging, ignore_errors=True)
            return False
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return True


def read_summary(out: Path, key: str) -> dict[str, Any] | None:
    path = variant_dir(out, key) / "summary.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))  # type: ignore[no-any-return]
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def remove_variant(out: Path, key: str) -> None:
    """Drops a stored variant (to retry a failed one)."""
    final = variant_dir(out, key)
    if final.exists():
        trash = final.with_name(f".trash-{key}-{uuid.uuid4().hex[:8]}")
        os.rename(final, trash)
        shutil.rmtree(trash, ignore_errors=True)


def clean_staging(out: Path) -> int:
    """Removes the temporary folders a killed run left; returns how many."""
    root = out / "variants"
    if not root.is_dir():
        return 0
    n = 0
    for p in root.iterdir():
        if p.name.startswith((".staging-", ".trash-")):
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    return n


def table(rows: list[dict[str, Any]], input_columns: list[str]) -> pd.DataFrame:
    """The summary table: one row per finished variant, in the sweep's order."""
    import pandas as pd

    cols = ["variant", "key", *input_columns, *OUTPUT_COLUMNS]
    df = pd.DataFrame(
        [{c: r.get(c) for c in cols} for r in sorted(rows, key=lambda r: r["variant"])], columns=cols
    )
    types = {"variant": "Int64", "key": "string", **OUTPUT_TYPES}
    for c, kind in types.items():
        if kind == "float64":
            df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    return df.astype({c: kind for c, kind in types.items() if kind != "float64"})


def write_table(out: Path, df: pd.DataFrame) -> None:
    """table.parquet and table.csv, each replaced atomically."""
    import tempfile

    for name in ("table.parquet", "table.csv"):
        fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.", suffix=".tmp")
        os.close(fd)
        try:
            if name.endswith(".parquet"):
                df.to_parquet(tmp, engine="pyarrow", index=False)
            else:
                df.to_csv(tmp, index=False)
            os.replace(tmp, out / name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def write_spec(out: Path, raw: dict[str, Any]) -> None:
    write_atomic(out / "sweep.json", json.dumps(raw, indent=1))
