"""The systemd unit, udev rules and install script in systemd/."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "kinect-nav.service"
RULES = ROOT / "systemd" / "60-kinect-nav.rules"
INSTALL = ROOT / "systemd" / "install.sh"
EXEC_START = "ExecStart=/opt/kinect-nav/venv/bin/kinect-nav run --config /etc/kinect-nav/robot.yaml"
#: the exposure `systemd-analyze security` gives the unit (docs/daemon.md); a change that raises it fails
MAX_EXPOSURE = 1.5

needs_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                                   reason="systemd-analyze is not installed (Debian package systemd)")


def _testable_unit(tmp_path: Path) -> Path:
    """A copy of the unit whose ExecStart binary exists here (verify checks that it is executable)."""
    text = UNIT.read_text()
    assert EXEC_START in text.splitlines()
    copy = tmp_path / "kinect-nav.service"
    copy.write_text(text.replace("/opt/kinect-nav/venv/bin/kinect-nav", sys.executable + " -m kinect_nav"))
    return copy


@needs_analyze
def test_systemd_unit_verifies_without_any_warning(tmp_path):
    unit = _testable_unit(tmp_path)
    proc = subprocess.run(["systemd-analyze", "verify", "--man=no", str(unit)],
                          capture_output=True, text=True, timeout=60)
    output = (proc.stdout + proc.stderr).strip()
    assert proc.returncode == 0, output
    assert output == "", f"systemd-analyze verify printed:\n{output}"


@needs_analyze
def test_systemd_unit_verify_catches_a_bad_unit(tmp_path):
    # the check above can fail: a typo in a directive is reported
    unit = _testable_unit(tmp_path)
    unit.write_text(unit.read_text().replace("ProtectClock=yes", "ProtectClok=yes"))
    proc = subprocess.run(["systemd-analyze", "verify", "--man=no", str(unit)],
                          capture_output=True, text=True, timeout=60)
    assert "ProtectClok" in proc.stdout + proc.stderr


@needs_analyze
def test_systemd_unit_security_exposure(tmp_path):
    unit = _testable_unit(tmp_path)
    proc = subprocess.run(["systemd-analyze", "security", "--offline=yes", "--no-pager", str(unit)],
                          capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    m = re.search(r"Overall exposure level for \S+: (\d+(?:\.\d+)?)", out)
    assert m, out
    exposure = float(m.group(1))
    assert exposure <= MAX_EXPOSURE, out


def _directives(text: str) -> dict[str, list[str]]:
    d: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        d.setdefault(key, []).append(value)
    return d


def test_systemd_unit_settings_the_robot_needs():
    d = _directives(UNIT.read_text())
    assert d["Type"] == ["notify"] and d["Restart"] == ["on-failure"]
    assert d["User"] == ["kinect-nav"] and d["SupplementaryGroups"] == ["dialout plugdev"]
    assert float(d["WatchdogSec"][0].rstrip("s")) > 0
    assert "StartLimitIntervalSec" in d and "StartLimitBurst" in d
    assert d["DevicePolicy"] == ["closed"]
    assert set(d["DeviceAllow"]) == {"char-ttyUSB rw", "char-ttyACM rw", "char-usb_device rw"}
    assert d["RestrictAddressFamilies"] == ["AF_UNIX AF_NETLINK"]
    assert d["CapabilityBoundingSet"] == [""]
    assert d["ProtectSystem"] == ["strict"] and d["NoNewPrivileges"] == ["yes"]
    assert "@system-service" in d["SystemCallFilter"]


def _rules() -> list[dict[str, str]]:
    out = []
    for line in RULES.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        pairs = re.findall(r'([A-Za-z_]+(?:\{[^}]*\})?)\s*(==|!=|\+=|:=|=)\s*"([^"]*)"', line)
        assert pairs, line
        rebuilt = ", ".join(f'{k}{op}"{v}"' for k, op, v in pairs)
        assert rebuilt.replace(" ", "") == line.replace(" ", ""), f"unparsable rule: {line}"
        out.append({k: v for k, _, v in pairs})
    return out


def test_systemd_udev_rules_for_the_kinect_and_ftdi():
    rules = _rules()
    kinect = {r["ATTR{idProduct}"]: r for r in rules if r.get("ATTR{idVendor}") == "045e"}
    assert set(kinect) == {"02ae", "02ad", "02b0"}
    for r in kinect.values():
        assert r["GROUP"] == "plugdev" and r["MODE"] == "0660" and r["SUBSYSTEM"] == "usb"
    ftdi = [r for r in rules if r.get("DRIVER") == "ftdi_sio"]
    assert ftdi and ftdi[0]["ATTR{latency_timer}"] == "1"
    text = RULES.read_text()
    assert text.count('SYMLINK+="motor-controller"') >= 3  # the commented templates


def test_systemd_install_script_is_valid_shell():
    proc = subprocess.run(["sh", "-n", str(INSTALL)], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    text = INSTALL.read_text()
    for step in ("useradd", "venv", "/etc/kinect-nav", "daemon-reload", "udevadm control --reload"):
        assert step in text
