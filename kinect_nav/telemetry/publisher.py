"""The telemetry encoder: Foxglove channels fed from a bounded queue on their own thread.

The caller (the replay loop, the daemon's detection loop) only appends references
to a deque: a frame (its colour and depth arrays, the Result), a motor command,
a status line.  The worker thread encodes the JPEG, the annotations, the scene and
the JSON, and logs them to one ``foxglove.Context`` whose sinks are the MCAP file
and/or the WebSocket server.  More than ``telemetry.queue_frames`` frames waiting:
the new one is dropped and counted (commands and status lines, a few bytes each,
are never dropped).  The server itself drops the oldest messages of a client whose
backlog (``telemetry.client_backlog``) is full, so a slow client slows nothing.
The encoder thread runs at nice +10 (Linux), so on a busy core the detection thread
is scheduled first.  The queued arrays are not copied: every source yields fresh arrays per frame
(recording readers decode anew, the capture backends copy out of the driver's
buffer), and nothing modifies a frame after it was processed.

MCAP (:class:`McapSink`): the daemon starts ``NAME-001.mcap``, ``NAME-002.mcap`` ...
past ``telemetry.mcap_max_mb`` and never overwrites an earlier file; a write error
(a full disk) or less free space than ``telemetry.mcap_min_free_mb`` stops MCAP
logging with one warning; nothing else is affected.
"""

from __future__ import annotations

import collections
import errno
import json
import logging
import math
import os
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from kinect_nav.errors import UsageError
from kinect_nav.telemetry import parse_live
from kinect_nav.telemetry.overlay import corridor_lines

log = logging.getLogger(__name__)

COLOR_TOPIC = "/camera/color/compressed"
DEPTH_TOPIC = "/camera/depth"
OVERLAY_TOPIC = "/corridor/overlay"
ESTIMATE_TOPIC = "/corridor/estimate"
FLOOR_TOPIC = "/corridor/floor"
STATUS_TOPIC = "/daemon/status"
COMMAND_TOPIC = "/motor/command"
COLOR_FRAME_ID = "kinect_color_optical"
FLOOR_FRAME_ID = "kinect_floor"
#: RGBA of the overlay's lines: left edge red, right edge blue, centre line yellow
LEFT_RGBA, RIGHT_RGBA, CENTRE_RGBA = (1.0, 0.2, 0.2, 1.0), (0.25, 0.45, 1.0, 1.0), (1.0, 0.9, 0.0, 1.0)
#: nice increment of the encoder thread (the detection thread keeps the process's priority)
ENCODER_NICE = 10
#: the free space is checked again after this many bytes written
FREE_CHECK_BYTES = 16 << 20

_NUM_OR_NULL = {"type": ["number", "null"]}
ESTIMATE_SCHEMA = {
    "type": "object",
    "title": "kinect_nav.ReplayLine",
    "description": "one line of kinect-nav replay's JSONL (shared/specs/replay-output.md)",
    "properties": {"frame": {"type": "integer"}, "timestamp": {"type": "number"}, "detected": {"type": "boolean"},
                   "heading_rad": _NUM_OR_NULL, "offset_m": _NUM_OR_NULL, "confidence": {"type": "number"},
                   "ms": {"type": "number"}, "left_seen": {"type": "boolean"}, "right_seen": {"type": "boolean"}},
}
COMMAND_SCHEMA = {
    "type": "object",
    "title": "kinect_nav.MotorCommand",
    "properties": {"type": {"type": "string", "enum": ["DRIVE", "STOP"]}, "seq": {"type": "integer"},
                   "heading_rad": _NUM_OR_NULL, "offset_m": _NUM_OR_NULL, "speed_mm_s": _NUM_OR_NULL,
                   "confidence": _NUM_OR_NULL, "reason": {"type": ["string", "null"]},
                   "reason_code": {"type": ["integer", "null"]}},
}
STATUS_SCHEMA = {"type": "object", "title": "kinect_nav.DaemonStatus",
                 "description": "the fields of the daemon's status line (docs/daemon.md)"}


def status_fields(line: str) -> dict:
    """The ``key=value`` fields of a status line; numbers as numbers, ``na`` as null, ``%`` dropped."""
    out: dict[str, Any] = {}
    for part in line.split():
        key, sep, value = part.partition("=")
        if not sep:
            continue
        v = value.rstrip("%")
        if v == "na":
            out[key] = None
            continue
        try:
            out[key] = int(v)
        except ValueError:
            try:
                f = float(v)
                out[key] = f if math.isfinite(f) else None
            except ValueError:
                out[key] = value
    return out


def command_fields(command: Any, seq: int) -> dict:
    """A DriveCommand or StopCommand of the daemon's policy as the /motor/command JSON."""
    from firmware_io.protocol import StopReason
    from kinect_nav.daemon.policy import DriveCommand

    if isinstance(command, DriveCommand):
        return {"type": "DRIVE", "seq": seq, "heading_rad": float(command.heading_rad),
                "offset_m": float(command.offset_m), "speed_mm_s": float(command.speed_limit_mm_s),
                "confidence": float(command.confidence), "reason": None, "reason_code": None}
    reason = int(command.reason)
    try:
        name = StopReason(reason).key
    except ValueError:   # a reason byte this version does not know
        name = str(reason)
    return {"type": "STOP", "seq": seq, "heading_rad": None, "offset_m": None, "speed_mm_s": 0.0,
            "confidence": None, "reason": name, "reason_code": reason}


class _GuardedFile:
    """The MCAP writer's file: a write error is remembered (and the data dropped), never raised."""

    def __init__(self, fh):
        self.fh = fh
        self.written = 0
        self.error: Optional[OSError] = None

    def write(self, data) -> int:
        n = len(data)
        if self.error is None:
            try:
                self.fh.write(data)
                self.written += n
            except OSError as exc:
                self.error = exc
        return n

    def seek(self, offset: int, whence: int = 0) -> int:
        try:
            return self.fh.seek(offset, whence)
        except OSError as exc:
            self.error = self.error or exc
            return 0

    def tell(self) -> int:
        return self.fh.tell()

    def flush(self) -> None:
        if self.error is None:
            try:
                self.fh.flush()
            except OSError as exc:
                self.error = exc

    def close(self) -> None:
        try:
            self.fh.close()
        except OSError as exc:
            self.error = self.error or exc


class McapSink:
    """One MCAP output of a Context: optional size rotation, full-disk protection."""

    def __init__(self, path: str | Path, context: Any, max_bytes: Optional[int], min_free_bytes: int,
                 overwrite: bool):
        self.base = Path(path)
        self.context = context
        self.max_bytes = max_bytes
        self.min_free_bytes = min_free_bytes
        self.number = 0
        self.files: list[Path] = []
        self.stopped: Optional[str] = None
        self._file: Optional[_GuardedFile] = None
        self._writer = None
        self._next_free_check = 0
        if self.base.is_dir():
            raise UsageError(f"--mcap {self.base}: is a directory (name the file)")
        if not self.base.parent.is_dir():
            raise UsageError(f"--mcap {self.base}: no such directory {self.base.parent}")
        if not overwrite:  # the daemon never overwrites the log of an earlier run
            while self._path(self.number).exists():
                self.number += 1
        self._open()

    def _path(self, n: int) -> Path:
        return self.base if n == 0 else self.base.with_name(f"{self.base.stem}-{n:03d}{self.base.suffix}")

    def _free_ok(self) -> bool:
        try:
            free = shutil.disk_usage(self.base.parent).free
        except OSError:
            return True
        if free < self.min_free_bytes:
            self.stop(f"{free / 1e6:.0f} MB free on {self.base.parent}, below telemetry.mcap_min_free_mb")
            return False
        return True

    def _open(self) -> None:
        import foxglove

        if not self._free_ok():
            return
        path = self._path(self.number)
        try:
            fh = open(path, "wb")
        except OSError as exc:
            if not self.files:
                raise UsageError(f"--mcap {path}: cannot write ({exc.strerror})") from exc
            self.stop(f"cannot open {path} ({exc.strerror})")
            return
        self._file = _GuardedFile(fh)
        self._writer = foxglove.open_mcap(self._file, context=self.context)
        self.files.append(path)
        self._next_free_check = FREE_CHECK_BYTES
        log.info("telemetry: writing %s", path)

    def _close_writer(self) -> None:
        writer, f = self._writer, self._file
        self._writer = self._file = None
        if writer is not None:
            try:
                writer.close()
            except Exception as exc:  # the Rust writer reports a failed final write
                log.debug("closing the MCAP writer: %s", exc)
        if f is not None:
            f.close()

    def check(self) -> None:
        """After each logged item: a write error stops logging; past the size, the next file."""
        f = self._file
        if f is None:
            return
        if f.error is not None:
            reason = "the disk is full" if f.error.errno == errno.ENOSPC else f"write error ({f.error.strerror})"
            self.stop(reason)
            return
        if f.written >= self._next_free_check:
            self._next_free_check = f.written + FREE_CHECK_BYTES
            if not self._free_ok():
                return
        if self.max_bytes is not None and f.written >= self.max_bytes:
            self._close_writer()
            self.number += 1
            self._open()

    def stop(self, reason: str) -> None:
        if self.stopped is None:
            self.stopped = reason
            log.warning("telemetry: MCAP logging stopped: %s (the run goes on without it)", reason)
        self._close_writer()

    def close(self) -> None:
        self._close_writer()


class Telemetry:
    """The spec's channels, fed off the caller's thread (see the module docstring)."""

    enabled = True

    def __init__(self, tcfg: Any, *, daemon: bool, calibration: Any = None, lossless: bool = False,
                 url_stream: Any = None):
        import foxglove
        from foxglove import channels as ch

        self.cfg = tcfg
        self.daemon = daemon
        self.calibration = calibration
        self.lossless = lossless
        self.url: Optional[str] = None
        self.context = foxglove.Context()
        ctx = self.context
        self._color = ch.CompressedImageChannel(COLOR_TOPIC, context=ctx)
        self._depth = ch.RawImageChannel(DEPTH_TOPIC, context=ctx) if tcfg.depth else None
        self._overlay = ch.ImageAnnotationsChannel(OVERLAY_TOPIC, context=ctx)
        self._estimate = foxglove.Channel(ESTIMATE_TOPIC, schema=ESTIMATE_SCHEMA, context=ctx)
        self._floor = ch.SceneUpdateChannel(FLOOR_TOPIC, context=ctx) if tcfg.floor else None
        self._status = self._command = None
        if daemon:
            self._status = foxglove.Channel(STATUS_TOPIC, schema=STATUS_SCHEMA, context=ctx)
            self._command = foxglove.Channel(COMMAND_TOPIC, schema=COMMAND_SCHEMA, context=ctx)
        self.mcap: Optional[McapSink] = None
        self.server = None
        self._seq = 0
        self._items: collections.deque = collections.deque()
        self._frames_waiting = 0
        self._cond = threading.Condition()
        self._closing = False
        self.frames_in = self.frames_published = self.frames_dropped = 0
        self.encode_ms: collections.deque = collections.deque(maxlen=1000)
        try:
            if tcfg.mcap:
                max_bytes = int(tcfg.mcap_max_mb * 1e6) if daemon else None
                self.mcap = McapSink(tcfg.mcap, ctx, max_bytes, int(tcfg.mcap_min_free_mb * 1e6),
                                     overwrite=not daemon)
            if tcfg.live:
                self._start_server(url_stream)
        except BaseException:
            self._close_sinks()
            raise
        self._thread = threading.Thread(target=self._work, name="telemetry", daemon=True)
        self._thread.start()

    def _start_server(self, url_stream: Any) -> None:
        import foxglove

        host, port = parse_live(self.cfg.live, "<config>", "telemetry.live")
        try:
            self.server = foxglove.start_server(name="kinect-nav", host=host, port=port, context=self.context,
                                                message_backlog_size=self.cfg.client_backlog)
        except Exception as exc:  # the SDK raises RuntimeError for a port in use or a bad address
            raise UsageError(f"--live {host}:{port}: cannot listen ({exc})") from exc
        shown = f"[{host}]" if ":" in host else host
        self.url = f"ws://{shown}:{self.server.port}"
        stream = url_stream if url_stream is not None else sys.stderr
        print(f"telemetry: live Foxglove view on {self.url}", file=stream, flush=True)

    # ---------------------------------------------------------------- caller's side (never blocks unless lossless)
    def frame(self, frame: Any, result: Any, calibration: Any = None, log_time_ns: Optional[int] = None) -> None:
        """Queue one processed frame; dropped (and counted) when the encoder is behind."""
        if result is None:  # the detector failed on this frame: nothing to show
            return
        if log_time_ns is None:
            arrival = getattr(frame, "arrival", 0.0)
            if self.daemon and arrival:
                log_time_ns = time.time_ns() - int((time.monotonic() - arrival) * 1e9)
            else:
                log_time_ns = int(round(float(getattr(result, "timestamp", 0.0)) * 1e9))
        item = ("frame", getattr(frame, "color", None), getattr(frame, "depth", None), result,
                calibration or self.calibration, log_time_ns)
        with self._cond:
            self.frames_in += 1
            if self.lossless:
                self._cond.wait_for(lambda: self._frames_waiting < self.cfg.queue_frames or self._closing)
            elif self._frames_waiting >= self.cfg.queue_frames:
                self.frames_dropped += 1
                return
            self._frames_waiting += 1
            self._items.append(item)
            self._cond.notify_all()

    def _put(self, item: tuple) -> None:
        with self._cond:
            self._items.append(item)
            self._cond.notify_all()

    def command(self, command: Any, log_time_ns: Optional[int] = None) -> None:
        """One DRIVE or STOP queued on the motor link (never dropped)."""
        if self._command is None:
            return
        self._seq += 1
        self._put(("json", self._command, command_fields(command, self._seq), log_time_ns or time.time_ns()))

    def status(self, line: str, log_time_ns: Optional[int] = None) -> None:
        """The daemon's status line, as its fields (never dropped)."""
        if self._status is None:
            return
        self._put(("json", self._status, status_fields(line), log_time_ns or time.time_ns()))

    def stats(self) -> dict:
        ms = sorted(self.encode_ms)
        return {"frames": self.frames_in, "published": self.frames_published, "dropped": self.frames_dropped,
                "encode_p50_ms": ms[len(ms) // 2] if ms else None,
                "mcap_files": [str(p) for p in self.mcap.files] if self.mcap else [],
                "mcap_stopped": self.mcap.stopped if self.mcap else None}

    # ---------------------------------------------------------------- worker
    def _work(self) -> None:
        try:  # Linux: a thread has its own nice value; the detection thread wins a contended core
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), ENCODER_NICE)
        except (OSError, AttributeError):  # pragma: no cover - other systems, or not permitted
            pass
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._items or self._closing)
                if not self._items:
                    return
                item = self._items.popleft()
                if item[0] == "frame":
                    self._frames_waiting -= 1
                    self._cond.notify_all()
            try:
                if item[0] == "frame":
                    t0 = time.perf_counter()
                    self._publish_frame(*item[1:])
                    self.encode_ms.append((time.perf_counter() - t0) * 1e3)
                    self.frames_published += 1
                else:
                    _, channel, data, log_ns = item
                    channel.log(json.dumps(data, allow_nan=False).encode(), log_time=log_ns)
            except Exception:  # telemetry must never take the run down
                log.exception("telemetry: publishing failed")
            if self.mcap is not None:
                self.mcap.check()

    def _publish_frame(self, color, depth, result, calib, log_ns: int) -> None:
        from foxglove import messages as m

        ts = m.Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)
        if color is not None and self._color.has_sinks():
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(color, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, int(self.cfg.jpeg_quality)])
            if ok:
                self._color.log(m.CompressedImage(timestamp=ts, frame_id=COLOR_FRAME_ID, data=buf.tobytes(),
                                                  format="jpeg"), log_time=log_ns)
        if depth is not None and self._depth is not None and self._depth.has_sinks():
            d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
            mm = np.clip(np.rint(d * 1000.0), 0, 65535).astype("<u2")
            self._depth.log(m.RawImage(timestamp=ts, frame_id=COLOR_FRAME_ID, width=mm.shape[1], height=mm.shape[0],
                                       encoding="16UC1", step=2 * mm.shape[1], data=mm.tobytes()), log_time=log_ns)
        want_overlay = self._overlay.has_sinks()
        want_floor = self._floor is not None and self._floor.has_sinks()
        if (want_overlay or want_floor) and calib is not None:
            lines = corridor_lines(result.edges, result.heading_rad, result.offset_m, calib)
            if want_overlay:
                self._overlay.log(self._annotations(m, ts, lines), log_time=log_ns)
            if want_floor:
                self._floor.log(self._scene(m, ts, lines), log_time=log_ns)
        if self._estimate.has_sinks():
            # exactly the replay line: the same dict, serialised as replay writes it
            self._estimate.log(json.dumps(result.to_json(), allow_nan=False).encode(), log_time=log_ns)

    @staticmethod
    def _annotations(m, ts, lines) -> Any:
        pts = []
        for arr, rgba, width in ((lines.left_px, LEFT_RGBA, 3.0), (lines.right_px, RIGHT_RGBA, 3.0),
                                 (lines.centre_px, CENTRE_RGBA, 4.0)):
            if arr is None:
                continue
            r, g, b, a = rgba
            pts.append(m.PointsAnnotation(timestamp=ts, type=m.PointsAnnotationType.LineStrip,
                                          points=[m.Point2(x=float(x), y=float(y)) for x, y in arr],
                                          outline_color=m.Color(r=r, g=g, b=b, a=a), thickness=width))
        return m.ImageAnnotations(timestamp=ts, points=pts)

    @staticmethod
    def _scene(m, ts, lines) -> Any:
        prims = []
        for arr, rgba in ((lines.left_floor, LEFT_RGBA), (lines.right_floor, RIGHT_RGBA),
                          (lines.centre_floor, CENTRE_RGBA)):
            if arr is None:
                continue
            r, g, b, a = rgba
            prims.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.03,
                                         points=[m.Point3(x=float(x), y=float(y), z=0.0) for x, y in arr],
                                         color=m.Color(r=r, g=g, b=b, a=a)))
        return m.SceneUpdate(entities=[m.SceneEntity(timestamp=ts, frame_id=FLOOR_FRAME_ID, id="corridor",
                                                     lines=prims)])

    # ---------------------------------------------------------------- end
    def close(self) -> None:
        """Publish what is queued, then close the MCAP file and stop the server."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._thread.join(timeout=10.0)
        self._close_sinks()
        s = self.stats()
        if s["dropped"]:
            log.warning("telemetry: %d of %d frames dropped (the encoder was behind)", s["dropped"], s["frames"])

    def _close_sinks(self) -> None:
        if self.mcap is not None:
            self.mcap.close()
        if self.server is not None:
            try:
                self.server.stop()
            except Exception as exc:  # pragma: no cover - stopping a server that already failed
                log.debug("stopping the live server: %s", exc)
            self.server = None
