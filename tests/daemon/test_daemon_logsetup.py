"""Daemon logging: one line per record, sd-daemon priority prefixes only under journald."""

from __future__ import annotations

import logging
import os
import sys

from kinect_nav.daemon.logsetup import OneLineFormatter, under_journald


def _record(level, msg, exc=False):
    exc_info = None
    if exc:
        try:
            raise ValueError("boom\nsecond line")
        except ValueError:
            exc_info = sys.exc_info()
    return logging.LogRecord("kinect_nav.daemon.loop", level, __file__, 1, msg, (), exc_info)


def test_daemon_logsetup_journald_prefixes():
    f = OneLineFormatter(journald=True)
    assert f.format(_record(logging.INFO, "status fps=15.0")) == "<6>kinect_nav.daemon.loop: status fps=15.0"
    assert f.format(_record(logging.WARNING, "w")).startswith("<4>")
    assert f.format(_record(logging.ERROR, "e")).startswith("<3>")
    assert f.format(_record(logging.DEBUG, "d")).startswith("<7>")


def test_daemon_logsetup_one_line_even_with_a_traceback():
    for journald in (True, False):
        text = OneLineFormatter(journald).format(_record(logging.ERROR, "two\nlines", exc=True))
        assert "\n" not in text and "ValueError" in text and "\x1b" not in text
    plain = OneLineFormatter(False).format(_record(logging.INFO, "hello"))
    assert plain.endswith("Z INFO kinect_nav.daemon.loop: hello")


def test_daemon_logsetup_journal_stream_must_match_stderr(tmp_path, monkeypatch):
    st = os.fstat(sys.stderr.fileno())
    assert under_journald({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"})
    assert not under_journald({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino + 1}"})  # a child's redirected stderr
    assert not under_journald({"JOURNAL_STREAM": "garbage"})
    assert not under_journald({})
