"""The ``kinect-nav`` command line.

Each subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable
taking the parsed ``argparse.Namespace`` and returning an exit status).  Heavy
imports happen inside ``func`` so that ``kinect-nav --help`` stays fast.

Errors: any :class:`kinect_nav.errors.KinectNavError` or
:class:`firmware_io.errors.FirmwareIOError` becomes one line on stderr and its
``exit_code``; a traceback is shown only with ``--debug`` or for real bugs.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from kinect_nav import __version__

#: Subcommand modules, in the order ``--help`` lists them.  A module that is
#: missing (a piece not yet written) is skipped, never fatal.
COMMANDS = [
    "synth",
    "replay",
    "convert",
    "eval",
    "run",
    "record",
    "calibrate",
    "mock_controller",
    "link_test",
    "config_cmd",
    "sim",
]

log = logging.getLogger(__name__)


def add_config_options(parser: argparse.ArgumentParser) -> None:
    """The options every command that uses the configuration takes."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="YAML configuration (default: the built-in defaults, see config/default.yaml)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override one configuration key (repeatable), e.g. --set detect.canny_low=40",
    )


def load_config_from_args(args: argparse.Namespace):
    """Load and validate the configuration named by ``--config``/``--set``."""
    from kinect_nav.config import load_config

    return load_config(getattr(args, "config", None), getattr(args, "overrides", []))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kinect-nav",
        description="Greenhouse corridor navigation from a Kinect v1.",
    )
    parser.add_argument("--version", action="version", version=f"kinect-nav {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (repeatable)")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"kinect_nav.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"kinect_nav.cli.{name}":
                continue
            raise
        module.register(sub)
    return parser


def _error_types():
    from kinect_nav.errors import KinectNavError

    types = [KinectNavError]
    try:
        from firmware_io.errors import FirmwareIOError

        types.append(FirmwareIOError)
    except ImportError:  # pragma: no cover - firmware_io is part of the package
        pass
    return tuple(types)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("kinect-nav: interrupted", file=sys.stderr)
        return 130
    except _error_types() as exc:
        if args.debug:
            raise
        print(f"kinect-nav: error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 1)
    except BrokenPipeError:
        return 0


def run() -> None:  # pragma: no cover - console script wrapper
    sys.exit(main())
