"""Writes a run's files: result.json and the exports, all or nothing.

Everything goes to a staging directory beside ``out`` first and is moved in when
complete, so a failed run never leaves a half-written result behind.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from .result import Result, replace_dir_atomic


def write_outputs(result: Result, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.staging-"))
    try:
        result.save(staging)
        write_exports(result, staging)
        replace_dir_atomic(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out


def write_exports(result: Result, directory: Path) -> None:
    from .export import write_meshes

    write_meshes(result, directory / "meshes")


def write_report(result: Result, directory: Path) -> None:
    """Report and figures from a saved result (no solving)."""
    from .export import write_meshes

    write_meshes(result, directory / "meshes")
