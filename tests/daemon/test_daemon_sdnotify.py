"""sd_notify by hand, against real AF_UNIX datagram sockets."""

from __future__ import annotations

import os
import socket
import uuid

import pytest

from kinect_nav.daemon.sdnotify import Notifier, watchdog_interval_s


def _receiver(tmp_path, abstract=False):
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if abstract:
        name = f"kinect-nav-test-{uuid.uuid4().hex}"
        sock.bind(b"\0" + name.encode())
        path = "@" + name
    else:
        path = str(tmp_path / "notify.sock")
        sock.bind(path)
    sock.settimeout(2.0)
    return sock, path


def _recv(sock) -> dict:
    data = sock.recv(4096).decode()
    assert data.endswith("\n")
    return dict(line.split("=", 1) for line in data.strip().split("\n"))


@pytest.mark.parametrize("abstract", [False, True])
def test_daemon_sdnotify_messages_arrive_in_order(tmp_path, abstract):
    sock, path = _receiver(tmp_path, abstract)
    with sock:
        n = Notifier.from_environment({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
        assert n.enabled and n.watchdog_s == 2.0
        assert n.ready(status="degraded: motor link down")
        assert n.watchdog()
        assert n.status("12.0 fps\nsecond line")
        assert n.stopping()
        ready = _recv(sock)
        assert ready["READY"] == "1"
        assert ready["STATUS"] == "degraded: motor link down"
        assert ready["MAINPID"] == str(os.getpid())
        assert _recv(sock) == {"WATCHDOG": "1"}
        assert _recv(sock) == {"STATUS": "12.0 fps second line"}  # a newline would start a new key
        assert _recv(sock)["STOPPING"] == "1"
        assert n.sent == 4 and n.watchdog_pings == 1
        n.close()


def test_daemon_sdnotify_without_socket_is_a_noop():
    n = Notifier.from_environment({})
    assert not n.enabled
    assert n.ready() is False
    assert n.watchdog_due() is False
    assert n.watchdog() is False


def test_daemon_sdnotify_send_failure_is_not_raised(tmp_path):
    n = Notifier(str(tmp_path / "nobody-listens.sock"), 1.0)
    assert n.notify(STATUS="x") is False
    assert n.errors == 1
    n.close()


def test_daemon_sdnotify_watchdog_paced_at_half_the_interval(tmp_path):
    sock, path = _receiver(tmp_path)
    with sock:
        n = Notifier(path, watchdog_s=1.0)
        assert n.watchdog_due(now=100.0)
        n.watchdog(now=100.0)
        assert not n.watchdog_due(now=100.49)
        assert n.watchdog_due(now=100.5)
        n.close()


def test_daemon_sdnotify_watchdog_pid_is_honoured():
    me = os.getpid()
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000"}) == 0.5
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(me)}) == 0.5
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(me + 1)}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "0"}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "soon"}) is None
    assert watchdog_interval_s({}) is None


def test_daemon_sdnotify_unset_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "s"))
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    n = Notifier.from_environment(unset=True)
    assert n.socket_path == str(tmp_path / "s")
    assert "NOTIFY_SOCKET" not in os.environ and "WATCHDOG_USEC" not in os.environ
    n.close()


def test_daemon_sdnotify_never_blocks_on_a_full_queue(tmp_path):
    sock, path = _receiver(tmp_path)
    with sock:
        n = Notifier(path, 1.0)
        t0 = __import__("time").monotonic()
        results = [n.status("x" * 200) for _ in range(5000)]  # nobody reads: the queue fills up
        assert __import__("time").monotonic() - t0 < 30
        assert results[0] is True and results[-1] is False and n.errors > 0
        n.close()
