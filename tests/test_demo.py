"""``make run`` (kinect_nav.demo): the drive is rendered once (at 15 fps, in worker processes)
and cached, the first DRIVE is reported, and the whole demo runs against the mock controller."""

from __future__ import annotations

import json
import os

import pytest

from kinect_nav import demo as D
from kinect_nav.recordings import open_recording


def test_first_drive_watcher_reads_the_log_as_it_grows(tmp_path):
    log = tmp_path / "controller.jsonl"
    w = D._FirstDrive(log)
    assert not w.poll()                      # no log yet
    log.write_text('{"t":0.1,"type":"PING","seq":0}\n{"t":0.2,"ty')
    assert not w.poll()
    with open(log, "a") as f:                # the half-written record is completed later
        f.write('pe":"DRIVE","seq":1}\n')
    assert w.poll() and w.poll()


def test_first_drive_watcher_ignores_other_records(tmp_path):
    log = tmp_path / "controller.jsonl"
    log.write_text('{"t":0.1,"type":"STOP","seq":0}\nnot json\n{"t":0.3,"type":"STATE","to_name":"DRIVE"}\n')
    assert not D._FirstDrive(log).poll()


def test_render_workers_one_per_free_cpu_at_most_the_maximum(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)), raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert D._render_workers() == D.MAX_RENDER_WORKERS
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert D._render_workers() == 2
    monkeypatch.setattr(os, "getloadavg", lambda: (1.5, 1.0, 1.0))     # the other core is busy
    assert D._render_workers() == 1
    monkeypatch.setattr(os, "getloadavg", lambda: (6.0, 6.0, 6.0))
    assert D._render_workers() == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert D._render_workers() == 1


def test_a_cached_drive_is_used_without_rendering(tmp_path, monkeypatch, capsys):
    drive = tmp_path / "drive"
    drive.mkdir()
    (drive / "rgb.txt").write_text("# cached\n")

    def no_render(*a, **k):
        raise AssertionError("rendered although a drive was cached")

    import kinect_nav.synth.suite as suite

    monkeypatch.setattr(suite, "generate", no_render)
    assert D.ensure_drive(drive, 30, None) is False
    assert "cached" in capsys.readouterr().out


def test_the_drive_is_rendered_once_at_the_lower_frame_rate(tmp_path, capsys):
    drive = tmp_path / "drive"
    (tmp_path / "drive.partial").mkdir()     # left by an interrupted run: replaced
    assert D.ensure_drive(drive, 2, None, workers=1, every=2) is True
    assert not (tmp_path / "drive.partial").exists()
    meta = json.loads((drive / "scenario.json").read_text())
    assert meta["name"] == "drive" and meta["frames"] == 2 and meta["fps"] == 15.0
    ts = open_recording(drive).timestamps()
    assert len(ts) == 2 and ts[1] - ts[0] == pytest.approx(1 / 15, abs=1e-5)
    assert D.ensure_drive(drive, 2, None) is False          # the second run: the cache
    out = capsys.readouterr().out
    assert "15 fps" in out and "cached" in out


def test_an_unknown_scenario_is_one_error(tmp_path):
    with pytest.raises(D.DemoError, match="no scenario"):
        D.ensure_drive(tmp_path / "drive", 2, "no_such_scenario", workers=1)
    assert not (tmp_path / "drive").exists()


def test_bad_numbers_are_a_usage_error(tmp_path):
    with pytest.raises(SystemExit) as e:
        D.main(["--frames", "0", "--out", str(tmp_path)])
    assert e.value.code == 2


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="the mock controller needs a pseudo-terminal")
def test_the_demo_drives_the_mock_controller(tmp_path, capsys):
    """The whole demo on a 2-frame drive: exit 0, a first DRIVE reported, the controller's log
    summarised, the debug video written at the recording's frame rate."""
    import cv2

    out = tmp_path / "demo"
    assert D.main(["--frames", "2", "--seconds", "10", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "first DRIVE at the controller" in text and "after the demo started" in text
    assert "[demo] OK" in text
    recs = [json.loads(x) for x in (out / "controller.jsonl").read_text().splitlines()]
    assert any(r["type"] == "DRIVE" for r in recs)
    assert (out / "demo_frame.png").is_file()
    cap = cv2.VideoCapture(str(out / "debug.avi"))
    assert cap.isOpened() and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(15.0)
    cap.release()
