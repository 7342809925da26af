"""``kinect-nav run``: the navigation daemon (docs/daemon.md)."""

from __future__ import annotations

import argparse

from kinect_nav.cli import add_config_options, load_config_from_args
from kinect_nav.cli.replay import add_telemetry_options, telemetry_config_from_args


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="the navigation daemon: capture, detect, steer, drive (systemd service)",
        description="Run the navigation loop: read the newest RGB-D frame, find the corridor, send one "
                    "DRIVE or STOP per frame to the motor controller. SIGTERM/SIGINT: STOP(shutdown) and "
                    "exit 0. SIGHUP: reload the configuration. Under systemd: Type=notify with watchdog.",
    )
    add_config_options(p)
    add_telemetry_options(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    cfg = telemetry_config_from_args(args, load_config_from_args(args))  # ConfigError -> one line, exit 2

    from kinect_nav.daemon.logsetup import setup_logging
    from kinect_nav.daemon.loop import Daemon
    from kinect_nav.daemon.sdnotify import Notifier

    level = cfg.logging.level
    if args.verbose >= 1:
        level = "DEBUG"
    setup_logging(level)

    def reload_config():
        return telemetry_config_from_args(args, load_config_from_args(args))

    daemon = Daemon(cfg, config_loader=reload_config if args.config or args.overrides else None,
                    notifier=Notifier.from_environment(unset=True))
    daemon.install_signal_handlers()
    return daemon.run()
