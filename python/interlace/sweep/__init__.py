"""Sweeps over crossing orders and design parameters, on Dask.

>>> import interlace
>>> table = interlace.sweep("examples/sweeps/trefoil.json", "out/sweep")   # pandas DataFrame

Submodules: :mod:`.spec` (the sweep file), :mod:`.axes` (crossing orders, parameter
axes), :mod:`.paths` (design fields by path), :mod:`.run` (Dask execution, progress),
:mod:`.worker` (one variant), :mod:`.store` (variant folders, the table), :mod:`.warm`
(warm starts), :mod:`.report` (``interlace sweep report``). Import them as
``from interlace.sweep.spec import load``: the name ``interlace.sweep`` is the function.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa


def sweep(
    spec: str | Path | dict[str, Any],
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    memory_limit: str | None = None,
    timeout: float | None = None,
    warm_start: bool | None = None,
    retry_failed: bool = False,
    arrow: bool = False,
    progress: IO[str] | None = sys.stderr,
) -> pd.DataFrame | pa.Table:
    """Runs (or resumes) a sweep and returns its table.

    ``spec`` is a sweep file's path or its parsed JSON (then a ``base`` path is relative
    to the working directory). ``out`` is the result store: rerunning with the same
    ``out`` skips every variant already stored there. ``scheduler`` is a Dask scheduler's
    address (default: a LocalCluster of ``workers`` processes, one per core).
    ``timeout`` (s per variant) and ``warm_start`` override the sweep file's. The table
    has one row per finished variant: the axes' values, ``status`` (ok, failed,
    timeout), ``error``, energies per stage, apex, utilisations, clearance, shell and
    timing columns. ``arrow=True`` returns a ``pyarrow.Table`` instead of a DataFrame.
    """
    from .run import run
    from .spec import from_dict, load

    s = from_dict(spec) if isinstance(spec, dict) else load(spec)
    df = run(
        s,
        out,
        scheduler=scheduler,
        workers=workers,
        memory_limit=memory_limit,
        timeout=timeout,
        warm_start=warm_start,
        retry_failed=retry_failed,
        stream=progress,
    )
    if arrow:
        import pyarrow as pa

        return pa.Table.from_pandas(df, preserve_index=False)
    return df


__all__ = ["sweep"]
