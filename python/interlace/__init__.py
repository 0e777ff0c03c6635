"""interlace: form-finding of actively bent, twisted and interlaced timber panels.

>>> import interlace
>>> design = interlace.load("examples/fig2-zero-twist-10m.json")
>>> result = interlace.solve(design)
>>> result.save("out/fig2")
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("interlace")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0"

from .design import Design, Material, Overlap, Panel, load  # noqa: E402
from .errors import DesignError, InterlaceError, SolveError  # noqa: E402
from .pipeline import solve  # noqa: E402
from .result import Result  # noqa: E402
from .sweep import sweep  # noqa: E402

__all__ = [
    "Design",
    "DesignError",
    "InterlaceError",
    "Material",
    "Overlap",
    "Panel",
    "Result",
    "SolveError",
    "__version__",
    "load",
    "solve",
    "sweep",
]
