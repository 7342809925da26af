"""``kinect-nav record OUTDIR``: record the capture source to the TUM layout.

Writes rgb/ and depth/ PNGs with rgb.txt/depth.txt, calibration.yaml (colour
intrinsics of the registered depth, and the mount) and accelerometer.txt, via
:class:`kinect_nav.recordings.TumWriter` (every image written atomically, each
index line appended only after its image is in place).  Every frame the source
delivers is recorded (the capture queue keeps all frames; a PNG writer thread
runs beside the registration).  A live frame counter goes to stderr.  Ctrl-C
or SIGTERM stops cleanly: frames already captured are written, the index files
are closed, and the recording reads back intact.
"""

from __future__ import annotations

import argparse
import logging
import queue
import signal
import sys
import threading
import time

from kinect_nav.cli import add_config_options

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record RGB-D frames from the capture source to a TUM-layout directory",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("outdir", metavar="OUTDIR", help="output directory (new or empty)")
    add_config_options(p)
    p.add_argument("--backend", choices=["files", "freenect", "openni2"],
                   help="capture backend (default: capture.backend of the configuration)")
    p.add_argument("--frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds")
    p.set_defaults(func=run)


class _Stop:
    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason = ""

    def __call__(self, signum, _frame) -> None:
        self.reason = signal.Signals(signum).name
        self.event.set()
        signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from kinect_nav.capture import open_capture
    from kinect_nav.cli import load_config_from_args
    from kinect_nav.errors import CaptureTimeout, DeviceLost, EndOfStream, UsageError
    from kinect_nav.recordings import TumWriter

    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames must be at least 1, got {args.frames}")
    if args.seconds is not None and not args.seconds > 0:
        raise UsageError(f"--seconds must be positive, got {args.seconds}")
    cfg = load_config_from_args(args)
    if args.backend:
        cfg = cfg.replace(capture=dataclasses.replace(cfg.capture, backend=args.backend))

    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    cam = open_capture(cfg, keep_all=True)
    writer = None
    writes: queue.Queue = queue.Queue(maxsize=64)
    write_error: list[BaseException] = []
    written = [0]
    end_reason = ""
    exit_code = 0
    tty = sys.stderr.isatty()

    def write_loop() -> None:
        while True:
            item = writes.get()
            if item is None:
                return
            if write_error:
                continue
            try:
                writer.write(*item)
                written[0] += 1
            except BaseException as exc:  # noqa: BLE001 - reported by the main thread
                write_error.append(exc)

    thread = None
    try:
        cam.open()
        writer = TumWriter(args.outdir, cam.calibration)
        thread = threading.Thread(target=write_loop, name="record-writer", daemon=True)
        thread.start()
        t0 = time.monotonic()
        last_report = 0.0
        last_ts = float("-inf")
        taken = bad = timeouts = 0
        while not stop.event.is_set():
            if args.frames is not None and taken >= args.frames:
                end_reason = f"{args.frames} frames"
                break
            if args.seconds is not None and time.monotonic() - t0 >= args.seconds:
                end_reason = f"{args.seconds:g} s"
                break
            if write_error:
                raise write_error[0]
            try:
                frame = cam.read(timeout_s=min(cfg.capture.timeout_s, 0.5))
            except CaptureTimeout:
                timeouts += 1
                continue
            except EndOfStream as exc:
                end_reason = f"end of stream ({exc})"
                break
            except DeviceLost as exc:
                end_reason = f"device lost ({exc})"
                exit_code = 1
                break
            if not frame.ok:
                bad += 1
                log.warning("record: bad frame %d skipped: %s", frame.index, frame.error)
                continue
            ts = frame.timestamp if frame.timestamp > last_ts else last_ts + 1e-6  # unique, increasing names
            last_ts = ts
            writes.put((frame.color, frame.depth, ts, frame.accel))
            taken += 1
            now = time.monotonic()
            if now - last_report >= (0.2 if tty else 5.0):
                last_report = now
                st = cam.stats()
                msg = (f"recording {args.outdir}: {taken} frames, {now - t0:.1f} s "
                       f"(dropped {st.dropped}, bad {bad})")
                sys.stderr.write(("\r" + msg) if tty else (msg + "\n"))
                sys.stderr.flush()
        if stop.event.is_set() and not end_reason:
            end_reason = f"stopped by {stop.reason}"
    finally:
        cam.close()
        if thread is not None:
            writes.put(None)
            thread.join()
        if writer is not None:
            writer.close()
        for s, h in old.items():
            signal.signal(s, h)
    if write_error:
        raise write_error[0]
    st = cam.stats()
    if tty:
        sys.stderr.write("\n")
    sys.stderr.write(f"recorded {written[0]} frames to {args.outdir} ({end_reason}; dropped {st.dropped}, "
                     f"bad {st.bad})\n")
    return exit_code
