"""Benchmark: DRIVE-to-ACK round trip of MotorLink over a pseudo-terminal against the mock controller.

The round trip is what ``MotorLink`` itself measures for every ACKed packet:
from just before the host writes the DRIVE to the moment its reader thread has
read the matching ACK (so it includes the writer thread's wake-up, the pty,
the mock's decoding and reply, and the reader thread's wake-up).

The mock controller runs in its own process (``kinect-nav mock-controller
--pty``), as the firmware would; ``--in-process`` runs it in this process
instead (sharing the GIL: slower, for comparison).

    .venv/bin/python benchmarks/bench_link.py            # 2000 DRIVEs at 200 Hz + 10 s at 30 Hz
    .venv/bin/python benchmarks/bench_link.py --count 500 --seconds 3 --json
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time

from firmware_io.link import MotorLink
from machine import describe  # benchmarks/machine.py (this script's folder is on sys.path)


def run_phase(port: str, count: int, rate_hz: float) -> dict:
    """Send ``count`` DRIVEs at ``rate_hz`` through a fresh MotorLink; its RTT statistics."""
    link = MotorLink(port).start()
    try:
        period = 1.0 / rate_hz
        time.sleep(0.2)  # the opening PING is answered
        next_t = time.monotonic()
        for i in range(count):
            link.drive(0.01 * (i % 50), -0.002 * (i % 30), 300, 0.9, True, True)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        time.sleep(0.1)
        st = link.stats()
    finally:
        link.close()
    return {"rate_hz": rate_hz, "drives": count, "sent": st.sent, "acknowledged": st.acknowledged,
            "missed": st.missed, "samples": st.rtt_samples, "p50_ms": st.rtt_p50_ms, "p99_ms": st.rtt_p99_ms,
            "max_ms": st.rtt_max_ms}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count", type=int, default=2000, help="DRIVEs in the fast phase (default 2000)")
    ap.add_argument("--rate-hz", type=float, default=200.0, help="rate of the fast phase (default 200)")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the 30 Hz phase (default 10)")
    ap.add_argument("--in-process", action="store_true", help="run the mock controller in this process")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    proc = None
    mock = None
    if args.in_process:
        from firmware_io.mock import MockController

        mock = MockController(keep_records=False).start()
        port = mock.path
    else:
        proc = subprocess.Popen([sys.executable, "-m", "kinect_nav", "mock-controller", "--pty"],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        first = proc.stdout.readline().split()
        if not first or first[0] != "PTY":
            print("bench_link: the mock controller did not start", file=sys.stderr)
            return 1
        port = first[1]
    try:
        phases = [run_phase(port, args.count, args.rate_hz),
                  run_phase(port, max(1, int(args.seconds * 30)), 30.0)]
    finally:
        if mock is not None:
            mock.stop()
        if proc is not None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(10)
    result = {"machine": describe(), "mock": "in-process" if args.in_process else "subprocess",
              "phases": phases}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"machine: {result['machine']}; mock controller: {result['mock']}")
        print(f"{'rate':>8} {'DRIVEs':>7} {'ACKed':>7} {'missed':>6} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}")
        for p in phases:
            print(f"{p['rate_hz']:>6.0f}Hz {p['drives']:>7} {p['acknowledged']:>7} {p['missed']:>6} "
                  f"{p['p50_ms']:>8.3f} {p['p99_ms']:>8.3f} {p['max_ms']:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
