"""interlace: form-finding of actively bent, twisted and interlaced timber panels.

>>> import interlace
>>> design = interlace.load("examples/fig2-zero-twist.json")
>>> result = interlace.solve(design, stages=("I",))
>>> result.save("out/fig2")  # doctest: +SKIP

See docs/api.md for building designs in code and sweeping parameters.
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("interlace")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0"

from .design import LIMITS, Design, Material, Overlap, Panel, ShellSettings, from_dict, load, validate  # noqa: E402
from .errors import DesignError, InterlaceError, Interrupted, SolveError  # noqa: E402
from .pipeline import solve  # noqa: E402
from .result import PanelState, Result, ShellStage, StageResult  # noqa: E402
from .sweep import sweep  # noqa: E402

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
