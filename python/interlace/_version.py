"""The installed package's version, read on first use: importlib.metadata costs ~25 ms
to import (email, zipfile, csv), paid by every `interlace` command before any work
if it were read when the package is imported."""

from __future__ import annotations

import functools


@functools.cache
def package_version() -> str:
    """interlace's version from its installed metadata; "0.0.0" in a source tree without an install."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("interlace")
    except PackageNotFoundError:
        return "0.0.0"
