import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from kinect_nav.config import Config, describe, load_config, template
from kinect_nav.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent


def test_defaults_are_the_papers():
    cfg = load_config()
    assert cfg.detect.depth_min_m == 1.2 and cfg.detect.depth_max_m == 3.8
    assert cfg.detect.floor_tolerance_m == 0.1
    assert cfg.detect.palette_colors == 8
    assert cfg.sensor.mount.height_m == 0.5 and cfg.sensor.mount.tilt_down_deg == 0.0
    assert cfg.serial.baudrate == 115200


def test_default_yaml_documents_every_key_with_the_builtin_default():
    text = (REPO / "config" / "default.yaml").read_text()
    assert text == template(), "config/default.yaml is stale: run `make config-template`"
    data = yaml.safe_load(text)
    for path, default, meta in describe():
        node = data
        for part in path.split("."):
            node = node[part]
        assert node == default, path
        assert f"# {meta['help']}" in text


@pytest.mark.parametrize("name", ["default.yaml", "bench.yaml", "robot.yaml"])
def test_shipped_configs_are_valid(name):
    path = REPO / "config" / name
    if not path.exists():
        pytest.skip(f"{name} not written yet")
    assert isinstance(load_config(path), Config)


def test_config_is_frozen():
    cfg = load_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.detect.canny_low = 1.0


def write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, key, problem", [
    ("capture:\n  backnd: files\n", "capture.backnd", "did you mean 'capture.backend'"),
    ("detect:\n  depth_min_m: near\n", "detect.depth_min_m", "must be a number"),
    ("detect:\n  palette_colors: 8.5\n", "detect.palette_colors", "must be an integer"),
    ("capture:\n  realtime: 3\n", "capture.realtime", "boolean"),
    ("sensor:\n  mount:\n    height_m: 7\n", "sensor.mount.height_m", "out of range"),
    ("capture:\n  backend: freenet\n", "capture.backend", "did you mean 'freenect'"),
    ("detect:\n  depth_min_m: 4.0\n", "detect.depth_min_m", "must be below"),
    ("detect:\n  median_ksize: 4\n", "detect.median_ksize", "odd"),
    ("detect: 5\n", "detect", "mapping"),
    ("bogus: {}\n", "bogus", "unknown key"),
])
def test_errors_name_file_key_and_problem(tmp_path, text, key, problem):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    msg = str(ei.value)
    assert str(p) in msg and key in msg and problem in msg
    assert "\n" not in msg


def test_malformed_yaml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_config(write(tmp_path, "detect: [\n"))
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "absent.yaml")


def test_set_overrides(tmp_path):
    cfg = load_config(write(tmp_path, "detect:\n  canny_low: 10\n"),
                      ["detect.canny_high=200", "serial.port=/dev/ttyUSB3", "capture.loop=true"])
    assert cfg.detect.canny_low == 10.0 and cfg.detect.canny_high == 200.0
    assert cfg.serial.port == "/dev/ttyUSB3" and cfg.capture.loop is True
    with pytest.raises(ConfigError, match="KEY.PATH=VALUE"):
        load_config(None, ["detect.canny_high"])
    with pytest.raises(ConfigError, match="unknown key"):
        load_config(None, ["detect.cany_high=3"])


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "kinect_nav", *args], capture_output=True, text=True, timeout=60)


def test_cli_config_check_ok_and_errors(tmp_path):
    ok = run_cli("config", "check", str(REPO / "config" / "default.yaml"))
    assert ok.returncode == 0, ok.stderr
    assert "valid" in ok.stdout and "backend: files" in ok.stdout
    bad = run_cli("config", "check", str(write(tmp_path, "serial:\n  baudrat: 9600\n")))
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "serial.baudrat" in lines[0] and "Traceback" not in bad.stderr
    missing = run_cli("config", "check", str(tmp_path / "nope.yaml"))
    assert missing.returncode == 2 and "no such file" in missing.stderr


def test_cli_version_and_help():
    v = run_cli("--version")
    assert v.returncode == 0 and v.stdout.startswith("kinect-nav ")
    h = run_cli("--help")
    assert h.returncode == 0 and "config" in h.stdout
