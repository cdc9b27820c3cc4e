"""The package layout that pyproject.toml cannot say: the top-level ``templates/``,
``static/`` and ``docs/`` of the source tree go into the wheel as package data under
``app/_assets/`` (found there by :mod:`app.core.resources`), so an installed HIPSTRESS
serves every page without a source checkout. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

#: Data-only packages of the wheel and the source directories they are built from.
ASSETS = {
    "app._assets.templates": "templates",
    "app._assets.static": "static",
    "app._assets.docs": "docs",
}

setup(
    packages=find_packages(include=["app", "app.*", "hipmodel", "hipmodel.*"]) + list(ASSETS),
    package_dir=ASSETS,
)
