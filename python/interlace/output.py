"""Writes a run's files: result.json and the exports, all or nothing.

Everything goes to a staging directory beside ``out`` first and is moved in when
complete, so a failed run never leaves a half-written result behind.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from .result import Result, replace_dir_atomic


def write_outputs(result: Result, out: str | Path, scale: float = 1.0) -> Path:
    """result.json and every export in ``out``; ``scale``: the SVG cutting sheets are 1:scale."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.staging-"))
    try:
        result.save(staging)
        write_exports(result, staging, scale)
        replace_dir_atomic(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out


def write_exports(result: Result, directory: Path, scale: float = 1.0) -> None:
    """Meshes (GLB, .3dm, PLY), report, figures, cut files and cutting sheets of a result."""
    from .export import write_meshes

    write_meshes(result, directory / "meshes")
    write_report(result, directory, scale)


def write_report(result: Result, directory: Path, scale: float = 1.0) -> None:
    """Report, figures and cutting sheets (also from a saved result: no solving)."""
    from .fabrication import write_fabrication
    from .plots import write_figures
    from .report import write_report as write_report_files

    write_report_files(result, directory)
    write_figures(result, directory / "figures")
    write_fabrication(result, directory / "fabrication", scale)
