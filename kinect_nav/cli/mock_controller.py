"""``kinect-nav mock-controller``: the motor controller's firmware, emulated (firmware_io.mock)."""

from __future__ import annotations

import argparse
import sys


def _probability(text: str) -> float:
    try:
        p = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= p <= 1.0:
        raise argparse.ArgumentTypeError(f"a probability must be in [0, 1], got {text}")
    return p


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v >= 0.0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mock-controller",
        help="emulate the motor controller (shared/specs/motor-link.md) on a pty or a serial port",
        description="Emulate the motor controller's firmware: ACK every valid packet, STATUS at 10 Hz, "
                    "the 300 ms failsafe, STOP, e-stop (toggle with SIGUSR1). With --pty (the default) "
                    "the first line on stdout is 'PTY <path>'. Runs until SIGINT/SIGTERM.")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--port", metavar="PATH", help="serve an existing serial port instead of a pty")
    where.add_argument("--pty", action="store_true", help="create a pseudo-terminal (the default)")
    p.add_argument("--link", metavar="PATH", help="also create a symlink PATH to the port, as udev would "
                                                  "(replaced atomically; removed on exit)")
    p.add_argument("--log", metavar="FILE.jsonl", help="one JSON object per received packet and state change")
    p.add_argument("--drop", type=_probability, default=0.0, metavar="P",
                   help="probability that a received packet is lost (not processed, not acknowledged)")
    p.add_argument("--corrupt", type=_probability, default=0.0, metavar="P",
                   help="probability that one bit of a packet is flipped, in each direction")
    p.add_argument("--corrupt-rx", type=_probability, default=None, metavar="P",
                   help="override --corrupt for received packets")
    p.add_argument("--corrupt-tx", type=_probability, default=None, metavar="P",
                   help="override --corrupt for sent packets (ACK, STATUS)")
    p.add_argument("--ack-delay-ms", type=_non_negative, default=0.0, metavar="N",
                   help="send each ACK N ms late (the spec allows 20; above 50 the host counts it missed)")
    p.add_argument("--disconnect-after", type=_non_negative, default=None, metavar="S",
                   help="close the port after S seconds (a simulated unplug) and exit")
    p.add_argument("--battery-mv", type=int, default=12600, metavar="MV", help="battery voltage reported")
    p.add_argument("--seed", type=int, default=None, help="random seed of the fault injection")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from firmware_io.mock import MockController
    from firmware_io.protocol import state_label

    if not 0 <= args.battery_mv <= 0xFFFF:
        from kinect_nav.errors import UsageError

        raise UsageError(f"--battery-mv must be in 0..65535, got {args.battery_mv}")
    mock = MockController(
        port=args.port, link_path=args.link, log_path=args.log, drop=args.drop, corrupt=args.corrupt,
        corrupt_rx=args.corrupt_rx, corrupt_tx=args.corrupt_tx, ack_delay_ms=args.ack_delay_ms,
        disconnect_after_s=args.disconnect_after, battery_mv=args.battery_mv, seed=args.seed,
        keep_records=False)
    done = threading.Event()

    def _quit(signum, frame):
        done.set()

    def _toggle_estop(signum, frame):
        mock.set_estop(mock.state != 3)

    old = {s: signal.signal(s, _quit) for s in (signal.SIGINT, signal.SIGTERM)}
    old[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, _toggle_estop)
    try:
        mock.start()
        print(f"{'PORT' if args.port else 'PTY'} {mock.path}", flush=True)
        if args.link:
            print(f"LINK {args.link}", flush=True)
        while not done.wait(0.1):
            if mock.disconnected.is_set():
                break
    finally:
        mock.stop()
        for s, h in old.items():
            signal.signal(s, h)
    snap = mock.snapshot()
    bad = ", ".join(f"{k} {v}" for k, v in snap["bad_by_reason"].items() if v) or "none"
    print(f"mock-controller: received DRIVE {snap['DRIVE']}, STOP {snap['STOP']}, PING {snap['PING']}, "
          f"unknown {snap['UNKNOWN']}; acked {snap['acked']} (rejected {snap['rejected']}); "
          f"dropped {snap['dropped']}; bad {snap['bad']} ({bad}); corrupted sent {snap['corrupted_tx']}; "
          f"STATUS sent {snap['status_sent']}; final state {state_label(snap['state'])}",
          file=sys.stderr)
    return 0
