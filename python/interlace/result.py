"""The result model: per-stage geometry, energies, stresses, reactions, clearances.

Everything here is derived from the solved state; nothing is re-solved. ``result.json``
is :meth:`Result.to_dict`; :meth:`Result.load` reads it back (for ``interlace report``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .design import Design, Panel
from .design import from_dict as design_from_dict

STAGES = ("I", "II", "III")


@dataclass
class PanelState:
    """One panel at the end of a stage."""

    name: str
    vertices: np.ndarray  # (n+1, 3) m
    theta: np.ndarray  # (n,) rad
    m1: np.ndarray  # (n, 3) width direction
    m2: np.ndarray  # (n, 3) panel normal
    curvature: np.ndarray  # (n-1, 2) per unit length (1/m): (strong axis κ1, weak axis κ2)
    twist_rate: np.ndarray  # (n-1,) rad/m
    energy: dict[str, float]

    def stresses(self, panel: Panel) -> dict[str, np.ndarray]:
        """Extreme-fibre stresses per interior vertex (Pa)."""
        m = panel.material
        return {
            "weak_axis_bending": m.E * panel.thickness * np.abs(self.curvature[:, 1]) / 2,
            "strong_axis_bending": m.E * panel.width * np.abs(self.curvature[:, 0]) / 2,
            "torsional_shear": m.G * panel.thickness * np.abs(self.twist_rate),
        }

    def to_dict(self, panel: Panel | None = None) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name,
            "vertices": self.vertices.tolist(),
            "theta": self.theta.tolist(),
            "m1": self.m1.tolist(),
            "m2": self.m2.tolist(),
            "curvature": self.curvature.tolist(),
            "twist_rate": self.twist_rate.tolist(),
            "energy": self.energy,
        }
        if panel is not None:
            s = self.stresses(panel)
            d["max_stress"] = {k: float(v.max(initial=0.0)) for k, v in s.items()}
            d["apex_height"] = float(self.vertices[:, 2].max() - min(panel.start[2], panel.end[2]))
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PanelState:
        return cls(
            name=d["name"],
            vertices=np.asarray(d["vertices"], dtype=float),
            theta=np.asarray(d["theta"], dtype=float),
            m1=np.asarray(d["m1"], dtype=float),
            m2=np.asarray(d["m2"], dtype=float),
            curvature=np.asarray(d["curvature"], dtype=float).reshape(-1, 2),
            twist_rate=np.asarray(d["twist_rate"], dtype=float),
            energy=dict(d["energy"]),
        )


@dataclass
class StageResult:
    name: str
    panels: list[PanelState]
    energy: dict[str, float]
    max_constraint_violation: float
    ipopt: dict[str, Any]
    reactions: list[dict[str, list[float]]]
    overlaps: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self, design: Design | None = None) -> dict[str, Any]:
        return {
            "panels": [p.to_dict(design.panels[k] if design else None) for k, p in enumerate(self.panels)],
            "energy": self.energy,
            "max_constraint_violation": self.max_constraint_violation,
            "ipopt": self.ipopt,
            "reactions": self.reactions,
            "overlaps": self.overlaps,
        }

    @classmethod
    def from_dict(cls, name: str, d: dict[str, Any]) -> StageResult:
        return cls(
            name=name,
            panels=[PanelState.from_dict(p) for p in d["panels"]],
            energy=dict(d["energy"]),
            max_constraint_violation=float(d["max_constraint_violation"]),
            ipopt=dict(d["ipopt"]),
            reactions=list(d["reactions"]),
            overlaps=list(d.get("overlaps", [])),
        )


@dataclass
class Result:
    """What :func:`interlace.solve` returns: the design and each stage's outcome."""

    design: Design
    stages: dict[str, StageResult]
    shell: dict[str, Any] | None = None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def final(self) -> StageResult:
        return self.stages[[s for s in STAGES if s in self.stages][-1]]

    def final_vertices(self) -> list[np.ndarray]:
        """Final centrelines: the shell stage's middle rows when it ran, else the last rod stage."""
        if self.shell and "panels" in self.shell:
            return [np.asarray(p["vertices"], dtype=float) for p in self.shell["panels"]]
        return [p.vertices for p in self.final.panels]

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "interlace_version": __version__,
            "units": {"length": "m", "force": "N", "energy": "J", "stress": "Pa", "angle": "rad"},
            "design": self.design.to_dict(),
            "stages": {k: v.to_dict(self.design) for k, v in self.stages.items()},
            "timings": self.timings,
        }
        if self.shell is not None:
            d["stages"]["shell"] = self.shell
        return d

    def save(self, directory: str | Path) -> Path:
        """Writes ``result.json`` (and whatever the exporters add) atomically into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        write_atomic(directory / "result.json", json.dumps(self.to_dict(), indent=1))
        return directory / "result.json"

    @classmethod
    def load(cls, path: str | Path) -> Result:
        path = Path(path)
        if path.is_dir():
            path = path / "result.json"
        d = json.loads(path.read_text(encoding="utf-8"))
        stages = {k: StageResult.from_dict(k, v) for k, v in d["stages"].items() if k in STAGES}
        return cls(
            design=design_from_dict(d["design"]),
            stages=stages,
            shell=d["stages"].get("shell"),
            timings=d.get("timings", {}),
        )


def write_atomic(path: Path, text: str) -> None:
    """Writes a file so that readers see either the old file or the whole new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def replace_dir_atomic(staging: Path, target: Path) -> None:
    """Moves a complete staging directory's contents into ``target``."""
    target.mkdir(parents=True, exist_ok=True)
    for item in staging.iterdir():
        dest = target / item.name
        if dest.is_dir() and not dest.is_symlink():
            shutil.rmtree(dest)
        elif dest.exists():
            dest.unlink()
        os.replace(item, dest)
