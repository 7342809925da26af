"""The randomised mode: draws from wide ranges, family labels, exact truth for every draw,
suite.json like --suite, deterministic files, rendering from any pose."""

from __future__ import annotations

import collections
import json
import math

import numpy as np
import pytest

from kinect_nav.errors import UsageError
from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
from kinect_nav.synth import randomized as RZ
from kinect_nav.synth import scene as S
from kinect_nav.synth import truth as T
from kinect_nav.synth.suite import FrameRenderer, generate_random, generate_scenario
from kinect_nav.synth.truthcheck import check_scenario

SMALL = TUM_DEFAULT_INTRINSICS.scaled(160, 120)


@pytest.fixture(scope="module")
def draws():
    return [RZ.random_draw(11, i) for i in range(300)]


def test_draw_is_a_pure_function_of_seed_and_index():
    a, da = RZ.random_draw(4, 17)
    b, db = RZ.random_draw(4, 17)
    assert a.parameters() == b.parameters() and da == db and a.name == b.name
    c, _ = RZ.random_draw(5, 17)
    assert c.parameters() != a.parameters()
    rng = np.random.default_rng(0)
    pa = a.poses(6, a.mount, rng)
    pb = b.poses(6, b.mount, np.random.default_rng(0))
    assert [(p.x, p.y, p.yaw_rad, p.mount) for p in pa] == [(p.x, p.y, p.yaw_rad, p.mount) for p in pb]


def test_draws_cover_the_ranges(draws):
    fam = collections.Counter(d["family"] for _, d in draws)
    assert set(fam) == set(RZ.FAMILY_WEIGHTS)
    neg = fam["negative"] / len(draws)
    assert 0.1 < neg < 0.25
    assert all((not sc.positive) == (d["family"] == "negative") for sc, d in draws)
    assert {d["floor"] for _, d in draws} == set(RZ.FLOORS)
    assert {d["beside"] for _, d in draws} == set(RZ.BESIDE)
    assert {d["light"] for _, d in draws} == set(RZ.LIGHTS)
    assert {d["layout"] for _, d in draws} == {"tum", "fakenect"}
    assert {d["negative"] for _, d in draws} - {None} == set(RZ.NEGATIVES)
    assert set(RZ.ROWS) <= {d["rows"] for _, d in draws}
    widths = [sc.scene.corridor_width for sc, _ in draws]
    assert 0.6 <= min(widths) < 0.7 and 1.3 < max(widths) <= 1.4
    tilts = [sc.mount.tilt_down_deg for sc, _ in draws]
    rolls = [sc.mount.roll_deg for sc, _ in draws]
    heights = [sc.mount.height_m for sc, _ in draws]
    assert min(tilts) >= 0 and 22 < max(tilts) <= 25 and max(np.abs(rolls)) > 5 and max(np.abs(rolls)) <= 6
    assert 0.3 <= min(heights) < 0.4 and 1.1 < max(heights) <= 1.2
    # only the family's own condition is strong
    for sc, d in draws:
        if d["family"] != "tilt_roll":
            assert sc.mount.tilt_down_deg <= 12 and abs(sc.mount.roll_deg) <= 2.5
        if d["family"] != "foil":
            assert not d["beside"].startswith("foil")
        if d["family"] != "hard_sun":
            assert d["light"] not in ("low_sun", "noon")
        if d["family"] != "side_path":
            assert sc.scene.side_path is None
        assert (sc.scene.bench_side != 0) == (d["family"] == "benches")
        # an edge needs a change of material, of height or something standing over it
        if d["beside"] == "same" or d["beside"] == d["floor"]:
            assert sc.scene.base != "none" or sc.scene.bench_side


def test_poses_keep_the_corridor_in_view(draws):
    hd, off = [], []
    for sc, d in draws[:80]:
        if not sc.positive:
            continue
        for p in sc.poses(8, sc.mount, np.random.default_rng(0)):
            h, o = p.truth()
            hd.append(h)
            off.append(o)
            assert abs(o) <= sc.scene.corridor_width / 2
            assert p.mount != sc.mount            # per-frame jitter
            assert abs(p.mount.tilt_down_deg - sc.mount.tilt_down_deg) < 2
    assert max(np.abs(hd)) > math.radians(15) and max(np.abs(hd)) <= math.radians(25.5)
    assert max(np.abs(off)) > 0.2


@pytest.mark.parametrize("index", range(6))
def test_random_truth_follows_the_definitions(index):
    """Every drawn combination's labels follow the truth definition (truthcheck's invariants)."""
    sc = RZ.random_scenario(3, index)
    n, invisible, edges, _nb, problems = check_scenario(sc, 3, "tum", 3, SMALL)
    assert problems == []
    assert n == 3 and edges.shape == (3, 2)


def test_random_suite_json_like_the_default_suite_and_deterministic(tmp_path):
    entries = generate_random(tmp_path / "a", 2, seed=9, frames=1, workers=1)
    suite = json.loads((tmp_path / "a" / "suite.json").read_text())
    assert set(suite) == {"seed", "scenarios"} and suite["seed"] == 9
    assert suite["scenarios"] == entries
    assert [e["name"] for e in entries] == [RZ.random_scenario(9, i).name for i in range(2)]
    assert all(set(e) == {"name", "family", "layout", "frames", "positive"} for e in entries)   # as --suite
    for e in entries:
        rec = tmp_path / "a" / e["name"]
        meta = json.loads((rec / "scenario.json").read_text())
        assert meta["family"] == e["family"] and meta["drawn"]["family"] == e["family"]
        assert meta["layout"] == e["layout"]
        truth = [json.loads(x) for x in (rec / "truth.jsonl").read_text().splitlines()]
        assert len(truth) == 1 and truth[0]["family"] == e["family"]
    # same seed, same files
    sc, drawn = RZ.random_draw(9, 0)
    generate_scenario(tmp_path / "b", sc, 1, 9, sc.suite_layout, extra={"drawn": drawn})
    for f in sorted((tmp_path / "b").rglob("*")):
        if f.is_file():
            assert f.read_bytes() == (tmp_path / "a" / sc.name / f.relative_to(tmp_path / "b")).read_bytes(), f


def test_random_count_must_be_positive(tmp_path):
    with pytest.raises(UsageError):
        generate_random(tmp_path, 0)


def test_render_any_pose_of_a_random_scene():
    """A simulator can render the scene from any pose: the truth is that pose's, the
    labelled corridor moves with the offset."""
    sc = next(s for s in (RZ.random_scenario(2, i) for i in range(40)) if s.positive and not s.scene.side_path)
    fr = FrameRenderer(sc, 2, "tum", 1, SMALL, y_range=(0.0, 6.0))
    centres = {}
    for off in (-0.1, 0.1):
        pose = T.Pose.from_truth(math.radians(4), off, 1.0, Mount(0.6, 8.0, 1.0))
        f = fr.render_pose(pose, 5)
        assert f["color"].shape == (120, 160, 3)
        assert f["truth"]["geometric_heading_rad"] == pytest.approx(math.radians(4), abs=1e-6)
        assert f["truth"]["geometric_offset_m"] == pytest.approx(off, abs=1e-6)
        assert f["truth"]["mount"] == {"height_m": 0.6, "tilt_down_deg": 8.0, "roll_deg": 1.0}
        o, M = pose.colour_camera()
        from kinect_nav.synth import render as R

        cls = R.render(fr.scene, o, M, SMALL, fr.light, want_rgb=False).cls
        cols = np.nonzero(cls[100] == S.FLOOR_CORRIDOR)[0]
        centres[off] = cols.mean()
    assert centres[0.1] < centres[-0.1]         # the corridor to the left: seen further left


def test_cli_random_usage_errors(tmp_path, capsys):
    from kinect_nav.cli import main

    assert main(["synth", str(tmp_path / "a"), "--random", "0"]) == 2
    assert main(["synth", str(tmp_path / "b"), "--random", "2", "--suite"]) == 2
    assert main(["synth", str(tmp_path / "c"), "--random", "2", "--layout", "tum"]) == 2
    err = capsys.readouterr().err
    assert "--random" in err and "Traceback" not in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_frames_rendered_in_worker_processes_give_the_same_files(tmp_path):
    """A recording rendered with its frames in two worker processes is byte-identical to the
    sequential one (the auto-exposure lag of a drive runs in frame order in the parent)."""
    from kinect_nav.synth.suite import MIN_FRAMES_PER_WORKER, generate

    n = 2 * MIN_FRAMES_PER_WORKER
    for w, d in ((1, "seq"), (2, "par")):
        generate(tmp_path / d, "drive", frames=n, seed=4, layout="tum", color_intrinsics=SMALL, workers=w)
    files = sorted(p.relative_to(tmp_path / "seq") for p in (tmp_path / "seq").rglob("*") if p.is_file())
    assert len(files) > 3 * n
    for f in files:
        assert (tmp_path / "seq" / f).read_bytes() == (tmp_path / "par" / f).read_bytes(), f


def test_every_nth_frame_is_the_same_drive_at_a_lower_frame_rate(tmp_path):
    """``every=2``: frame i is frame 2i of the 30 fps drive (same scene, pose, timestamp, depth
    noise, truth); only the colour differs, by the auto-exposure lag, which keeps its time
    constant; in worker processes the files are the same."""
    from kinect_nav.recordings import open_recording
    from kinect_nav.synth.suite import MIN_FRAMES_PER_WORKER, generate

    n = 2 * MIN_FRAMES_PER_WORKER
    generate(tmp_path / "full", "drive", frames=2 * n, seed=4, layout="tum", color_intrinsics=SMALL)
    generate(tmp_path / "half", "drive", frames=n, seed=4, layout="tum", color_intrinsics=SMALL, every=2)
    generate(tmp_path / "half2", "drive", frames=n, seed=4, layout="tum", color_intrinsics=SMALL, every=2,
             workers=2)
    full = [json.loads(x) for x in (tmp_path / "full" / "truth.jsonl").read_text().splitlines()]
    half = [json.loads(x) for x in (tmp_path / "half" / "truth.jsonl").read_text().splitlines()]
    assert len(half) == n
    for i, t in enumerate(half):
        assert t["frame"] == i
        assert {k: v for k, v in t.items() if k != "frame"} == {k: v for k, v in full[2 * i].items() if k != "frame"}
    meta = json.loads((tmp_path / "half" / "scenario.json").read_text())
    assert meta["fps"] == 15.0 and meta["every"] == 2 and meta["frames"] == n
    assert "every" not in json.loads((tmp_path / "full" / "scenario.json").read_text())
    rf, rh = open_recording(tmp_path / "full"), open_recording(tmp_path / "half")
    assert rh.timestamps() == rf.timestamps()[::2]
    ff = list(rf)
    for i, fh in enumerate(rh):
        f2 = ff[2 * i]
        assert np.array_equal(fh.depth, f2.depth), i
        assert (tmp_path / "half" / "truth" / f"{i:06d}.png").read_bytes() == \
            (tmp_path / "full" / "truth" / f"{2 * i:06d}.png").read_bytes()
        assert np.abs(fh.color.astype(int) - f2.color.astype(int)).mean() < 12
    files = sorted(p.relative_to(tmp_path / "half") for p in (tmp_path / "half").rglob("*") if p.is_file())
    for f in files:
        assert (tmp_path / "half" / f).read_bytes() == (tmp_path / "half2" / f).read_bytes(), f


def test_every_must_be_positive():
    with pytest.raises(UsageError):
        FrameRenderer(RZ.random_draw(3, 0)[0], 0, "tum", 2, every=0)


def test_some_recordings_are_at_night_under_the_lamps(draws):
    """A share of every family but hard sun is drawn at night under the assimilation lamps (sodium
    or LED); ``lamps=False`` gives the draw of the generator before the lamps: the same draw but
    for the light (the lamps have a random stream of their own)."""
    lit = [d for _, d in draws if d.get("lamps")]
    assert 0.06 < len(lit) / sum(d["family"] != "hard_sun" for _, d in draws) < 0.2
    assert {d["lamps"] for d in lit} == set(RZ.LAMPS)
    assert all(d["light"] == "lamps" and d["family"] != "hard_sun" for d in lit)
    for i, (sc, d) in enumerate(draws[:150]):
        sc0, d0 = RZ.random_draw(11, i, lamps=False)
        assert "lamps" not in d0 and d0["light"] != "lamps"
        if d.get("lamps"):
            assert sc.scene.light == "lamps" and sc0.scene.light != "lamps"
            assert {k: v for k, v in d.items() if k not in ("light", "lamps")} == \
                {k: v for k, v in d0.items() if k != "light"}
            assert sc.mount == sc0.mount and sc.scene.corridor_width == sc0.scene.corridor_width
        else:
            assert sc0.parameters() == sc.parameters() and d0 == d


@pytest.mark.parametrize("kind", RZ.LAMPS)
def test_the_lamps_colour_the_scene_and_the_night_outside_is_dark(kind, draws):
    """Sodium lamps make the frame orange (red over blue), LED lamps magenta (red and blue over
    green), beyond what the camera's white balance takes out; the sky and the glass are dark, so
    the top of the frame is darker against its bottom than by day."""
    i, sc = next((i, sc) for i, (sc, d) in enumerate(draws) if d.get("lamps") == kind and sc.positive)
    day = RZ.random_scenario(11, i, lamps=False)
    got = {}
    for name, s in (("lamps", sc), ("day", day)):
        fr = FrameRenderer(s, 11, "tum", 1, SMALL)
        c = fr.render_pose(fr.poses[0], 0)["color"].astype(np.float64)
        r, g, b = c.reshape(-1, 3).mean(axis=0)
        got[name] = (r / b, (r + b) / (2 * g), c[:20].mean() / c[-40:].mean())
    if kind == "hps":
        assert got["lamps"][0] > 1.2 * got["day"][0]
    else:
        assert got["lamps"][1] > 1.1 * got["day"][1]
    assert got["lamps"][2] < got["day"][2]


def test_cli_no_lamps_is_for_the_random_mode(tmp_path, capsys):
    from kinect_nav.cli import main

    assert main(["synth", str(tmp_path / "a"), "--no-lamps"]) == 2
    err = capsys.readouterr().err
    assert "--no-lamps" in err and "Traceback" not in err


def test_some_recordings_have_a_fogged_lens(draws):
    """A share of every family but hard sun is drawn with condensation on the lens: the image
    blurred and veiled, depth lost in blotches; ``fog=False`` gives the draw before the fog (the
    fog has a random stream of its own)."""
    fogged = [(sc, d) for sc, d in draws if d.get("fog")]
    assert 0.05 < len(fogged) / sum(d["family"] != "hard_sun" for _, d in draws) < 0.16
    assert all(sc.colour.veil > 0 and sc.colour.blur_sigma >= 1.8 and sc.depth.blob_drop > 0 and
               d["family"] != "hard_sun" for sc, d in fogged)
    for i, (sc, d) in enumerate(draws[:150]):
        sc0, d0 = RZ.random_draw(11, i, fog=False)
        assert "fog" not in d0 and sc0.colour.veil == 0.0
        if d.get("fog"):
            assert {k: v for k, v in d.items() if k != "fog"} == d0
            assert sc.scene == sc0.scene and sc.mount == sc0.mount
        else:
            assert sc0.parameters() == sc.parameters() and d0 == d


def test_a_fogged_lens_lowers_the_contrast_and_loses_depth(draws):
    """The fogged frame of a draw against the same draw with a clear lens: less contrast in the
    colour image (its grey standard deviation), fewer depth readings."""
    i = next(i for i, (sc, d) in enumerate(draws) if d.get("fog") and sc.positive)
    got = {}
    for name, s in (("fog", RZ.random_scenario(11, i)), ("clear", RZ.random_scenario(11, i, fog=False))):
        fr = FrameRenderer(s, 11, "tum", 1, SMALL)
        f = fr.render_pose(fr.poses[0], 0)
        grey = f["color"].astype(np.float64).mean(axis=2)
        got[name] = (float(grey.std()), float(np.mean(np.asarray(f["depth"]) > 0)))
    assert got["fog"][0] < 0.9 * got["clear"][0]
    assert got["fog"][1] < got["clear"][1]


def test_cli_no_fog_is_for_the_random_mode(tmp_path, capsys):
    from kinect_nav.cli import main

    assert main(["synth", str(tmp_path / "a"), "--no-fog"]) == 2
    err = capsys.readouterr().err
    assert "--no-fog" in err and "Traceback" not in err
