"""The backend registry: ``capture.backend`` names a class in BACKENDS, built by its ``from_config``."""

from __future__ import annotations

import dataclasses

import pytest

from kinect_nav import capture
from kinect_nav.capture import BACKENDS, backend_class, open_capture, register_backend
from kinect_nav.capture.base import CaptureSource
from kinect_nav.capture.files import FilesSource
from kinect_nav.capture.freenect import FreenectSource
from kinect_nav.capture.openni2 import OpenNI2Source
from kinect_nav.config import load_config
from kinect_nav.errors import BackendUnavailable, ConfigError


def with_backend(name: str, *overrides: str):
    cfg = load_config(None, list(overrides))
    return cfg.replace(capture=dataclasses.replace(cfg.capture, backend=name))


@pytest.fixture
def registry():
    """BACKENDS as it was before the test (a test may register names)."""
    saved = dict(BACKENDS)
    yield BACKENDS
    BACKENDS.clear()
    BACKENDS.update(saved)


def test_every_configurable_backend_is_registered_with_one_constructor_shape():
    import typing

    from kinect_nav.config import CaptureConfig

    names = typing.get_args(typing.get_type_hints(CaptureConfig)["backend"])
    assert set(names) <= set(BACKENDS)
    for name, cls in (("files", FilesSource), ("freenect", FreenectSource), ("openni2", OpenNI2Source)):
        assert backend_class(name) is cls and issubclass(cls, CaptureSource)
        assert cls.from_config.__func__ is not CaptureSource.from_config.__func__  # each backend has its own


def test_open_capture_builds_each_backend_from_the_config(tmp_path):
    files = open_capture(load_config(None, [f"capture.path={tmp_path}", "capture.loop=true"]), keep_all=True)
    assert isinstance(files, FilesSource) and files.loop and files.keep_all and not files.is_open
    kinect = open_capture(load_config(None, ["capture.backend=freenect", "capture.device=1"]))
    assert isinstance(kinect, FreenectSource) and kinect.device_index == 1 and not kinect.is_open
    assert kinect.calibration.color.fx == pytest.approx(529.215)  # the Kinect v1 default of recordings.md
    xtion = open_capture(load_config(None, ["capture.backend=openni2", "capture.device=Dummy"]))
    assert isinstance(xtion, OpenNI2Source) and xtion.uri == b"Dummy" and not xtion.is_open


def test_a_setting_the_backend_cannot_use_is_a_config_error():
    # (the files backend's empty capture.path: tests/capture/test_capture_files.py)
    with pytest.raises(ConfigError, match="capture.device.*device index.*'Dummy'"):
        open_capture(load_config(None, ["capture.backend=freenect", "capture.device=Dummy"]))


def test_unknown_backend_is_a_config_error_listing_the_names():
    with pytest.raises(ConfigError, match="capture.backend") as exc:
        open_capture(with_backend("kinect2"))
    assert "'kinect2'" in str(exc.value) and "files, freenect, openni2" in str(exc.value)


def test_a_registered_backend_is_opened_by_name_and_imported_lazily(registry, tmp_path):
    register_backend("recording", "kinect_nav.capture.files:FilesSource")
    assert BACKENDS["recording"] == "kinect_nav.capture.files:FilesSource"  # not imported yet
    cam = open_capture(with_backend("recording", f"capture.path={tmp_path}"))
    assert isinstance(cam, FilesSource) and BACKENDS["recording"] is FilesSource

    class Paced(FilesSource):
        @classmethod
        def from_config(cls, config, keep_all=False):
            return cls(config.capture.path, realtime=True, keep_all=keep_all)

    register_backend("paced", Paced)
    cam = open_capture(with_backend("paced", f"capture.path={tmp_path}", "capture.realtime=false"))
    assert type(cam) is Paced and cam.realtime


def test_a_backend_that_cannot_be_imported_is_unavailable(registry):
    register_backend("sim", "kinect_nav.no_such_module:SimSource")
    with pytest.raises(BackendUnavailable, match="'sim'.*no_such_module"):
        open_capture(with_backend("sim"))
    register_backend("sim2", "kinect_nav.capture.files:NoSuchClass")
    with pytest.raises(BackendUnavailable, match="NoSuchClass"):
        capture.backend_class("sim2")
    with pytest.raises(ValueError):
        register_backend("", FilesSource)
