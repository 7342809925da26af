"""``kinect-nav config check FILE`` / ``kinect-nav config show``."""

from __future__ import annotations

import argparse
import sys

from kinect_nav.cli import add_config_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="validate a configuration and print the effective values")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    check = csub.add_parser("check", help="validate FILE and print the effective configuration")
    check.add_argument("file", metavar="FILE")
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE")
    check.set_defaults(func=_check)
    show = csub.add_parser("show", help="print the effective configuration")
    add_config_options(show)
    show.set_defaults(func=_show)
    keys = csub.add_parser("keys", help="list every key with its type, unit, range and meaning")
    keys.set_defaults(func=_keys)
    tmpl = csub.add_parser("template", help="print the commented default configuration (config/default.yaml)")
    tmpl.set_defaults(func=lambda a: (sys.stdout.write(__import__("kinect_nav.config").config.template()), 0)[1])
    p.set_defaults(func=lambda a: (p.print_help(sys.stderr), 2)[1])


def _check(args: argparse.Namespace) -> int:
    from kinect_nav.config import dump_yaml, load_config

    cfg = load_config(args.file, args.overrides)
    sys.stdout.write(f"# {args.file}: valid\n")
    sys.stdout.write(dump_yaml(cfg))
    return 0


def _show(args: argparse.Namespace) -> int:
    from kinect_nav.cli import load_config_from_args
    from kinect_nav.config import dump_yaml

    sys.stdout.write(dump_yaml(load_config_from_args(args)))
    return 0


def _keys(args: argparse.Namespace) -> int:
    from kinect_nav.config import describe

    for path, default, meta in describe():
        unit = f" [{meta['unit']}]" if meta.get("unit") else ""
        rng = ""
        if meta.get("min") is not None or meta.get("max") is not None:
            rng = f" range {meta.get('min')}..{meta.get('max')}"
        print(f"{path} = {default!r}{unit}{rng}: {meta['help']}")
    return 0
