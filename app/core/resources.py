"""Where the files the application serves and reads are found.

An installed wheel carries them as package data of :mod:`app`: the templates, static
files and documentation under ``app/_assets/`` (``setup.py`` maps the top-level
``templates/``, ``static/`` and ``docs/`` of the source tree there) and the reference
data under ``app/reference/``. A source checkout (an editable install, the tests) has no
``app/_assets/``: the top-level directories themselves are used. Nothing depends on the
working directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import Literal

__all__ = ["asset_dir", "reference_dir", "Asset"]

Asset = Literal["templates", "static", "docs"]


def _package_dir() -> Path:
    root = files("app")
    if not isinstance(root, Path):  # a zip import: Jinja2 and StaticFiles need folders
        raise RuntimeError("HIPSTRESS must be installed as files, not imported from a zip")
    return root


def asset_dir(name: Asset) -> Path:
    """The directory of ``name``: the packaged copy when there is one, else the source
    tree's (the checkout next to the ``app`` package).

    Raises
    ------
    FileNotFoundError
        When neither exists (a broken installation), naming both places looked at.
    """
    packaged = _package_dir() / "_assets" / name
    if packaged.is_dir():
        return packaged
    source = _package_dir().parent / name
    if source.is_dir():
        return source
    raise FileNotFoundError(f"HIPSTRESS {name} not found in {packaged} nor {source}")


def reference_dir(name: str) -> Path:
    """The folder of the reference data set ``name`` shipped in the package
    (``app/reference/<name>``, with its attribution and licence)."""
    return _package_dir() / "reference" / name
