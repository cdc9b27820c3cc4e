"""``hipstress`` command line: one sub-command module per concern.

Each module in :data:`COMMAND_MODULES` exposes ``register(subparsers)``; heavy imports
happen inside the handlers so that ``hipstress analyse`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: Sub-command modules, registered in this order.
COMMAND_MODULES = ["app.cli.analyse", "app.cli.optimise", "app.cli.validate", "app.cli.batch",
                   "app.cli.nomograms", "app.cli.activity", "app.cli.cup", "app.cli.backup",
                   "app.cli.check", "app.cli.server"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="hipstress",
        description="Biomechanical assessment of the hip from an AP radiograph.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a sub-command module not written yet
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hipstress`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
