"""interlace: form-finding of actively bent, twisted and interlaced timber panels.

>>> import interlace
>>> design = interlace.load("examples/fig2-zero-twist.json")
>>> result = interlace.solve(design, stages=("I",))
>>> result.save("out/fig2")  # doctest: +SKIP

See docs/api.md for building designs in code and sweeping parameters.
"""

from ._version import package_version as _package_version
from .design import LIMITS, Design, Material, Overlap, Panel, ShellSettings, from_dict, load, validate
from .errors import DesignError, InterlaceError, Interrupted, SolveError
from .pipeline import solve
from .result import PanelState, Result, ShellStage, StageResult
from .sweep import sweep


def __getattr__(name: str) -> str:
    """``interlace.__version__``, read from the installed metadata on first use (see _version)."""
    if name == "__version__":
        return _package_version()
    raise AttributeError(f"module 'interlace' has no attribute {name!r}")


__all__ = [
    "LIMITS",
    "Design",
    "DesignError",
    "InterlaceError",
    "Interrupted",
    "Material",
    "Overlap",
    "Panel",
    "PanelState",
    "Result",
    "ShellSettings",
    "ShellStage",
    "SolveError",
    "StageResult",
    "__version__",
    "from_dict",
    "load",
    "solve",
    "sweep",
    "validate",
]
