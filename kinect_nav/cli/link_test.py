"""``kinect-nav link-test``: drive a motor controller through MotorLink at 30 Hz, show STATUS, print stats."""

from __future__ import annotations

import argparse
import sys

from kinect_nav.cli import add_config_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "link-test",
        help="send DRIVE to a motor controller at 30 Hz, show its STATUS live, print the link statistics",
        description="A bench tool for the motor controller: sends a constant DRIVE through the host's "
                    "MotorLink (with its PINGs, ACK tracking and reconnects) for --seconds, shows the "
                    "controller's STATUS on stderr, sends STOP(shutdown) at the end or on Ctrl-C and "
                    "prints the link statistics on stdout. Serial settings come from the configuration "
                    "(serial.*); --port overrides serial.port.")
    p.add_argument("--port", metavar="PATH", help="device path, pty path or pyserial URL (default: serial.port)")
    p.add_argument("--heading-deg", type=float, default=0.0, metavar="H",
                   help="heading correction, degrees, positive = toward the robot's left (default 0)")
    p.add_argument("--offset-m", type=float, default=0.0, metavar="O",
                   help="lateral offset, metres, positive = centre line to the left (default 0)")
    p.add_argument("--speed-mm-s", type=float, default=200.0, metavar="V", help="speed limit, mm/s (default 200)")
    p.add_argument("--confidence", type=float, default=1.0, metavar="C", help="confidence 0..1 (default 1)")
    p.add_argument("--edges", choices=("both", "left", "right", "none"), default="both",
                   help="which corridor edges the DRIVE says were seen (default both)")
    p.add_argument("--seconds", type=float, default=5.0, metavar="S", help="how long to drive (default 5)")
    p.add_argument("--rate-hz", type=float, default=30.0, metavar="HZ", help="DRIVE rate (default 30)")
    p.add_argument("--json", action="store_true", help="print the statistics as one JSON object")
    add_config_options(p)
    p.set_defaults(func=_run)


def _check(args: argparse.Namespace) -> None:
    import math

    from kinect_nav.errors import UsageError

    for name in ("heading_deg", "offset_m", "speed_mm_s", "confidence", "seconds", "rate_hz"):
        v = getattr(args, name)
        if not math.isfinite(v):
            raise UsageError(f"--{name.replace('_', '-')} must be a finite number, got {v}")
    if not 0.0 <= args.confidence <= 1.0:
        raise UsageError(f"--confidence must be in [0, 1], got {args.confidence}")
    if args.seconds < 0:
        raise UsageError(f"--seconds must not be negative, got {args.seconds}")
    if not 0.1 <= args.rate_hz <= 1000:
        raise UsageError(f"--rate-hz must be in [0.1, 1000], got {args.rate_hz}")
    if not 0 <= args.speed_mm_s <= 65535:
        raise UsageError(f"--speed-mm-s must be in [0, 65535], got {args.speed_mm_s}")


def _status_line(link, elapsed: float) -> str:
    from firmware_io.protocol import state_label

    st = link.stats()
    rep = link.status
    if rep is None:
        ctl = "no STATUS yet"
    else:
        s = rep.status
        ctl = (f"state {s.state} {state_label(s.state)}, battery {s.battery_mv / 1000:.2f} V, "
               f"wheels L {s.left_wheel_mm_s} R {s.right_wheel_mm_s} mm/s, faults 0x{s.fault_bits:02X}, "
               f"age {rep.age_s * 1000:.0f} ms")
    return (f"{elapsed:5.1f} s  link {'up' if st.connected else 'DOWN'}  {ctl}  |  sent {st.sent} "
            f"acked {st.acknowledged} missed {st.missed} reconnects {st.reconnects}")


def _run(args: argparse.Namespace) -> int:
    import json
    import math
    import signal
    import threading
    import time

    from firmware_io.link import MotorLink
    from kinect_nav.cli import load_config_from_args

    _check(args)
    cfg = load_config_from_args(args)
    link = MotorLink.from_config(cfg.serial, port=args.port)
    heading = math.radians(args.heading_deg)
    left = args.edges in ("both", "left")
    right = args.edges in ("both", "right")
    # validate the command before opening anything (NaN etc. raise EncodeError)
    from firmware_io.protocol import Drive

    Drive.from_floats(heading, args.offset_m, args.speed_mm_s, args.confidence, left, right)

    interrupted = threading.Event()

    def _on_signal(signum, frame):
        interrupted.set()

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stderr.isatty()
    try:
        link.start()  # PortUnavailable (exit status 3) if the port cannot be opened
    except BaseException:
        for s, h in old.items():
            signal.signal(s, h)
        raise
    try:
        t0 = time.monotonic()
        period = 1.0 / args.rate_hz
        next_t = t0
        next_line = t0 + (0.1 if tty else 1.0)
        while not interrupted.is_set():
            now = time.monotonic()
            if now - t0 >= args.seconds:
                break
            if now >= next_t:
                link.drive(heading, args.offset_m, args.speed_mm_s, args.confidence, left, right)
                next_t += period
                if next_t < now:  # fell behind: do not burst
                    next_t = now + period
            if tty:
                if now >= next_line:
                    sys.stderr.write("\r" + _status_line(link, now - t0) + "\x1b[K")
                    sys.stderr.flush()
                    next_line = now + 0.1
            elif now >= next_line:
                print(_status_line(link, now - t0), file=sys.stderr, flush=True)
                next_line += 1.0
            interrupted.wait(max(0.0, min(next_t, t0 + args.seconds) - time.monotonic()))
        final = _status_line(link, time.monotonic() - t0)
        if tty:
            sys.stderr.write("\r" + final + "\x1b[K\n")
        else:
            print(final, file=sys.stderr, flush=True)
    finally:
        link.close()  # STOP(shutdown), waits for its ACK briefly
        for s, h in old.items():
            signal.signal(s, h)
    st = link.stats()
    if args.json:
        d = st.to_dict()
        d["interrupted"] = interrupted.is_set()
        print(json.dumps(d, sort_keys=True))
    else:
        def ms(v):
            return "n/a" if v is None else f"{v:.2f} ms"
        print(f"sent:          {st.sent} (DRIVE {st.sent_drive}, PING {st.sent_ping}, STOP {st.sent_stop})")
        print(f"acknowledged:  {st.acknowledged} (rejected {st.rejected}, unknown type {st.unknown_type})")
        print(f"missed:        {st.missed} (late ACKs {st.late_acks})")
        print(f"round trip:    p50 {ms(st.rtt_p50_ms)}, p99 {ms(st.rtt_p99_ms)}, max {ms(st.rtt_max_ms)} "
              f"({st.rtt_samples} samples)")
        print(f"reconnects:    {st.reconnects} (links lost {st.links_lost})")
        print(f"CRC errors:    {st.crc_errors} (decode errors {st.decode_errors}: "
              + (", ".join(f"{k} {v}" for k, v in st.drops.items() if v) or "none") + ")")
        print(f"STATUS:        {st.status_received} received"
              + ("" if link.status is None else f", last state {link.status.status.state_name}"))
    if st.acknowledged == 0 and st.late_acks == 0:
        print("kinect-nav: error: the controller never acknowledged a packet", file=sys.stderr)
        return 1
    return 0
