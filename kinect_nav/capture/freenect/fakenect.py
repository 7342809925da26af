"""fakenect: Debian's libfreenect replacement that plays a fakenect-layout recording.

A process plays a recording through the freenect backend when it starts with
``LD_LIBRARY_PATH=/usr/lib/<multiarch>/fakenect FAKENECT_PATH=<recording>``
(the dynamic loader reads LD_LIBRARY_PATH only at process start):
:func:`fakenect_env` builds that environment for a child process.  This module
holds everything the backend knows about that environment: where the library
is, which recording is played (:func:`playback_recording`, refusing the cases
in which fakenect would end the process), the recorded TIMEs it plays
(:func:`played_times`), the files it cannot play (:func:`check_playable`) and
the recording's own calibration (:func:`playback_calibration`).
"""

from __future__ import annotations

import logging
import os
import sysconfig
from pathlib import Path
from typing import Optional

from kinect_nav.capture.freenect.bindings import HEIGHT, LIBRARY, WIDTH
from kinect_nav.errors import BackendUnavailable
from kinect_nav.recordings.calibration import Calibration, load_calibration
from kinect_nav.recordings.reader import FAKENECT_NAME

log = logging.getLogger(__name__)

ENV_PATH = "FAKENECT_PATH"


def playing() -> Optional[Path]:
    """The recording named by ``FAKENECT_PATH``, if set (whichever library is loaded)."""
    p = os.environ.get(ENV_PATH)
    return Path(p) if p else None


def playback_recording() -> Path:
    """The recording the loaded fakenect library will play; :class:`BackendUnavailable`
    where fakenect would end the process instead (``FAKENECT_PATH`` unset: its
    ``freenect_init`` calls ``exit(1)``; no INDEX.txt there)."""
    p = playing()
    if p is None:
        raise BackendUnavailable("freenect capture: the fakenect library is loaded (LD_LIBRARY_PATH) "
                                 f"but {ENV_PATH} is not set; set it to a fakenect-layout recording")
    if not (p / "INDEX.txt").is_file():
        raise BackendUnavailable(f"freenect capture: {ENV_PATH}={p} has no INDEX.txt (not a fakenect recording)")
    return p


def playback_calibration(calibration: Calibration) -> Calibration:
    """``calibration``, or the played recording's ``calibration.yaml`` (with ``calibration``
    as its fallbacks) when ``FAKENECT_PATH`` names a recording that has one: so that
    the freenect backend registers depth exactly as the files backend does."""
    p = playing()
    if p is None or not (p / "calibration.yaml").is_file():
        return calibration
    return load_calibration(p / "calibration.yaml", calibration)


def played_times(recording: Path) -> tuple[list[float], list[float]]:
    """The TIME of every r- and d- file of the recording's INDEX.txt, in playback (file) order.

    fakenect plays every line in order, so the k-th colour callback is the k-th
    r- line: its recorded TIME becomes ``Frame.timestamp``.
    """
    rgb: list[float] = []
    depth: list[float] = []
    try:
        lines = (recording / "INDEX.txt").read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return rgb, depth
    for line in lines:
        m = FAKENECT_NAME.match(line.strip())
        if m and m.group(1) in "rd":
            (rgb if m.group(1) == "r" else depth).append(float(m.group(2)))
    return rgb, depth


def check_playable(recording: str | Path) -> list[str]:
    """Warn about files fakenect cannot play: it exit()s the process on a missing file and
    reads past the end of a truncated one.  Returns the problems (also logged)."""
    problems = []
    root = Path(recording)
    try:
        names = [s.strip() for s in (root / "INDEX.txt").read_text(errors="replace").splitlines() if s.strip()]
    except OSError as exc:
        return [f"INDEX.txt: {exc}"]
    need = {"r": WIDTH * HEIGHT * 3, "d": WIDTH * HEIGHT * 2}
    for n, name in enumerate(names, 1):
        p = root / name
        try:
            size = p.stat().st_size
        except OSError:
            problems.append(f"INDEX.txt line {n}: {name} is missing (fakenect will end the process there)")
            continue
        if name[:1] in need and size < need[name[:1]]:
            problems.append(f"INDEX.txt line {n}: {name} is truncated ({size} bytes)")
    for msg in problems[:5]:
        log.warning("fakenect playback of %s: %s", recording, msg)
    if len(problems) > 5:
        log.warning("fakenect playback of %s: %d more unplayable files", recording, len(problems) - 5)
    return problems


def fakenect_library_dir() -> Optional[str]:
    """Debian's fakenect directory (``/usr/lib/<multiarch>/fakenect``), if installed."""
    candidates = []
    arch = sysconfig.get_config_var("MULTIARCH")
    if arch:
        candidates.append(f"/usr/lib/{arch}/fakenect")
    candidates += ["/usr/lib/fakenect", "/usr/local/lib/fakenect", "/usr/lib64/fakenect"]
    for d in candidates:
        if os.path.isfile(os.path.join(d, LIBRARY)):
            return d
    return None


def fakenect_env(recording: str, base: Optional[dict] = None) -> dict:
    """Environment for a child process that plays ``recording`` through fakenect."""
    d = fakenect_library_dir()
    if d is None:
        raise BackendUnavailable("fakenect library not found; install it: apt-get install libfreenect-bin")
    env = dict(os.environ if base is None else base)
    env["LD_LIBRARY_PATH"] = d + (os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env[ENV_PATH] = str(recording)
    return env
