"""The ``dem-drum`` command.

Each subcommand lives in its own module exposing ``register(subparsers)``; the module sets
``func`` on its parser.  Modules import heavy dependencies (taichi, matplotlib) only inside
their ``func`` so that ``--help`` is instant.  Library errors (:class:`DemDrumError`) are
printed as one line on stderr and turned into the error's exit code (2 for bad input).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from . import __version__
from .errors import DemDrumError

#: subcommand modules, in the order they appear in ``--help``
COMMAND_MODULES = (
    "dem_drum.commands.single_particle",
    "dem_drum.commands.run",
    "dem_drum.commands.analyze",
    "dem_drum.commands.sweep",
    "dem_drum.commands.quench",
    "dem_drum.commands.dispersion",
    "dem_drum.commands.reseed",
)


def add_config_args(p: argparse.ArgumentParser) -> None:
    """The CONFIG positional and repeatable ``--set dotted.key=value`` shared by commands."""
    p.add_argument("config", metavar="CONFIG", help="YAML configuration file (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set bead.radius=1.4e-4 (value parsed as YAML); repeatable")


def load_from_args(args: argparse.Namespace):
    """Load the config named by ``args.config`` with ``args.overrides`` applied."""
    from .config import load_config, parse_overrides

    return load_config(args.config, parse_overrides(args.overrides))


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's convention too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="dem-drum",
        description=("Discrete-element simulation of glass beads in a horizontal, water-filled rotating "
                     "tube (Breu, Kruelle & Rehberg): the single-particle model, the many-bead DEM and "
                     "the seed's pattern analysis and protocols (sweep, quench)."),
    )
    parser.add_argument("--version", action="version", version=f"dem-drum {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_ArgumentParser)
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:  # a command module not built yet
            if e.name == name:
                continue
            raise
        mod.register(sub)
    return parser


def quiet_taichi() -> None:
    """Keep Taichi's import banner off stdout (it would precede a command's --json object);
    an explicit ENABLE_TAICHI_HEADER_PRINT in the environment wins."""
    import os

    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")


def main(argv=None) -> int:
    quiet_taichi()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        rc = args.func(args)
    except DemDrumError as e:
        print(f"dem-drum {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print(f"dem-drum {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
