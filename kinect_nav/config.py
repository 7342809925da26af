"""Typed, frozen configuration, validated once.

The schema is the dataclasses below: each field carries its type, default,
unit, help text and range in its metadata (:func:`opt`).  :func:`load_config`
reads a YAML file, applies ``--set key.path=value`` overrides and returns a
:class:`Config`; anything wrong raises :class:`~kinect_nav.errors.ConfigError`
naming the file, the key path and the problem.  The rest of the code reads
only these objects, never raw dicts.

``config/default.yaml`` documents every key; a test checks that it matches the
defaults here exactly.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import yaml

from kinect_nav.errors import ConfigError

_NO_DEFAULT = object()


def opt(default: Any, help: str, *, unit: str = "", min: float | None = None,
        max: float | None = None, min_exclusive: bool = False) -> Any:
    """A configuration field with its documentation and range."""
    meta = {"help": help, "unit": unit, "min": min, "max": max, "min_exclusive": min_exclusive}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta)


def section(cls: type, help: str) -> Any:
    return field(default_factory=cls, metadata={"help": help, "section": True})


# --------------------------------------------------------------------------- schema

@dataclass(frozen=True)
class SimConfig:
    scenario: str = opt("paper_concrete", "the synthetic scenario (kinect-nav synth --list) whose scene, mount and "
                                          "sensor models the simulated row uses")
    seed: int = opt(0, "scene seed: the same seed gives the same row and the same run", min=0, max=2**31 - 1)
    row_length_m: float = opt(8.0, "distance to drive from the start pose (the run's goal)", unit="m",
                              min=0.2, max=200.0)
    row_end: bool = opt(False, "the rows end (then the end wall) just past the goal: the robot must stop before "
                               "the wall")
    start_offset_m: float = opt(0.08, "start pose: left of the centre line", unit="m", min=-1.0, max=1.0)
    start_yaw_deg: float = opt(5.0, "start pose: turned left of the corridor direction", unit="deg",
                               min=-45.0, max=45.0)
    fps: float = opt(10.0, "simulated frame rate: the pose advances 1/fps of simulated time per frame",
                     unit="Hz", min=0.5, max=60.0)
    width: int = opt(640, "rendered image width (the Kinect's intrinsics scaled to it)", unit="px",
                     min=64, max=1280)
    height: int = opt(480, "rendered image height", unit="px", min=48, max=960)
    speed_m_s: float = opt(0.4, "robot cruise speed: it drives at min(this, the DRIVE's speed limit)", unit="m/s",
                           min=0.0, max=3.0)
    gain_heading: float = opt(1.5, "steering law: yaw rate per radian of DRIVE heading", unit="1/s",
                              min=0.0, max=50.0)
    gain_offset: float = opt(2.0, "steering law: yaw rate per metre of DRIVE offset", unit="rad/(m s)",
                             min=0.0, max=50.0)
    max_yaw_rate_deg_s: float = opt(30.0, "steering law: the yaw rate is clipped to +- this", unit="deg/s",
                                    min=0.1, max=360.0)
    footprint_length_m: float = opt(0.7, "robot footprint along its heading (collision check)", unit="m",
                                    min=0.05, max=5.0)
    footprint_width_m: float = opt(0.5, "robot footprint across (collision check)", unit="m", min=0.05, max=5.0)
    camera_ahead_m: float = opt(0.0, "the camera ahead of the footprint's front edge (negative: behind it)",
                                unit="m", min=-5.0, max=5.0)
    pivot_behind_camera_m: float = opt(0.0, "motion model: the point the robot turns about (a differential "
                                            "drive's axle midpoint) this far behind the camera, along the "
                                            "heading; 0: it turns about the camera, its body trailing",
                                       unit="m", min=0.0, max=5.0)
    end_after_stop_s: float = opt(3.0, "a run ends once the robot has stood still this long (simulated time)",
                                  unit="s", min=0.1, max=600.0)
    step_timeout_s: float = opt(10.0, "lock-step: longest wait (wall clock) for the command of a frame before "
                                      "the simulated clock goes on without it", unit="s", min=0.05, max=600.0)
    world: str = opt("", "set by kinect-nav sim: the JSON scene description the sim capture backend renders")
    socket: str = opt("", "set by kinect-nav sim: the lock-step clock's Unix socket")


@dataclass(frozen=True)
class CaptureConfig:
    backend: Literal["files", "freenect", "openni2", "sim"] = opt(
        "files", "where frames come from: files (a recording), freenect (Kinect v1 via libfreenect), openni2, "
                 "sim (a synthetic row rendered from the simulated robot's pose, kinect-nav sim)")
    path: str = opt("", "files backend: the recording directory (TUM or fakenect layout)")
    realtime: bool = opt(True, "files backend: pace frames by the recording's timestamps (false: as fast as possible)")
    loop: bool = opt(False, "files backend: start again at the end of the recording")
    device: str = opt("", "freenect: device index (empty = 0); openni2: device URI (empty = first device)")
    timeout_s: float = opt(1.0, "longest wait for one frame before the camera counts as failing",
                           unit="s", min=0.01, max=60.0)
    reopen_initial_s: float = opt(0.5, "first wait before reopening a lost camera", unit="s", min=0.01, max=60.0)
    reopen_max_s: float = opt(5.0, "longest wait between reopen attempts (doubling back-off)",
                              unit="s", min=0.01, max=600.0)
    calibration: str = opt("", "calibration.yaml for a live sensor (intrinsics, depth_to_color, mount); "
                               "empty = the default Kinect v1 calibration and sensor.mount")
    # ROS bags as recordings (shared/specs/telemetry.md): empty = chosen automatically by type
    rgb_topic: str = opt("", "files backend, ROS bag: the colour topic (empty = chosen by type)")
    depth_topic: str = opt("", "files backend, ROS bag: the depth topic (empty = chosen by type, registered "
                               "depth preferred)")
    info_topic: str = opt("", "files backend, ROS bag: the colour camera's CameraInfo topic (empty = chosen "
                              "automatically)")
    sim: SimConfig = section(SimConfig, "sim backend and kinect-nav sim: the simulated row, robot and clock "
                                        "(docs/sim.md)")


@dataclass(frozen=True)
class MountConfig:
    height_m: float = opt(0.50, "optical centre above the floor", unit="m", min=0.05, max=3.0)
    tilt_down_deg: float = opt(0.0, "rotation about the sensor's left axis; positive = looking down",
                               unit="deg", min=-45.0, max=89.0)
    roll_deg: float = opt(0.0, "rotation about the optical axis; positive = left side raised",
                          unit="deg", min=-45.0, max=45.0)


@dataclass(frozen=True)
class SensorConfig:
    mount: MountConfig = section(MountConfig, "how the Kinect is mounted (calibration.yaml's mount wins on replay)")


@dataclass(frozen=True)
class SerialConfig:
    port: str = opt("loop://", "motor controller: a device path (/dev/motor-controller), a pty path, "
                               "or a pyserial URL such as loop://")
    baudrate: int = opt(115200, "serial speed", unit="baud", min=300, max=12_000_000)
    bytesize: Literal[5, 6, 7, 8] = opt(8, "data bits")
    parity: Literal["N", "E", "O", "M", "S"] = opt("N", "parity: N, E, O, M or S")
    stopbits: Literal[1, 1.5, 2] = opt(1, "stop bits")
    rtscts: bool = opt(False, "hardware flow control")
    exclusive: bool = opt(True, "open the port exclusively (refuse a second user)")
    ack_timeout_ms: float = opt(50.0, "a packet without an ACK within this counts as missed", unit="ms",
                                min=1.0, max=5000.0)
    missed_acks_lost: int = opt(5, "consecutive missed ACKs that mean the link is lost", min=1, max=1000)
    ping_interval_ms: float = opt(100.0, "send PING when nothing was sent for this long", unit="ms",
                                  min=10.0, max=250.0)
    reconnect_initial_s: float = opt(0.5, "first wait before reopening a lost port", unit="s",
                                     min=0.01, max=60.0)
    reconnect_max_s: float = opt(5.0, "longest wait between reopen attempts (doubling back-off)", unit="s",
                                 min=0.01, max=600.0)


@dataclass(frozen=True)
class DetectConfig:
    depth_min_m: float = opt(1.2, "nearest depth used for 3D points (paper: 1.2 m)", unit="m", min=0.3, max=10.0)
    depth_max_m: float = opt(3.8, "farthest depth used for 3D points (paper: 3.8 m)", unit="m", min=0.5, max=12.0)
    floor_tolerance_m: float = opt(0.1, "corridor candidates lie within this of the floor height (paper: 0.1 m)",
                                   unit="m", min=0.005, max=1.0)
    palette_colors: int = opt(8, "octree colour quantisation palette size (paper: 8)", min=2, max=64)
    median_ksize: int = opt(5, "median filter aperture before Canny (odd)", unit="px", min=1, max=15)
    canny_low: float = opt(15.0, "Canny hysteresis low threshold", min=0.0, max=1000.0)
    canny_high: float = opt(45.0, "Canny hysteresis high threshold", min=0.0, max=2000.0)
    column_tolerance: int = opt(3, "corresponding-edge search half-width around a root-edge pixel (paper's x)",
                                unit="px", min=0, max=50)
    mode: Literal["full", "paper", "depth_only", "color_only"] = opt(
        "full", "full: the paper plus gap bridging and lighting robustness; paper: as published; "
                "depth_only / color_only: the baselines")
    color_space: Literal["chroma", "rgb"] = opt(
        "chroma", "colour space of the octree quantisation: chroma (normalised rg + weak brightness, robust "
                  "to shadows and exposure) or rgb (the paper's)")
    brightness_weight: float = opt(0.25, "chroma space: weight of the brightness channel", min=0.0, max=1.0)
    floor_fit: bool = opt(True, "full mode: fit this frame's floor plane to the candidates and measure heights "
                                "from it with floor_fine_tolerance_m")
    floor_fine_tolerance_m: float = opt(0.02, "full mode: height tolerance around the fitted floor plane",
                                        unit="m", min=0.005, max=1.0)
    depth_veto: bool = opt(True, "full mode: pixels whose valid depth is off the floor are not dominant colour")
    inward_search_px: int = opt(14, "full mode: root edges and corresponding edges may lie this far inward of "
                                    "the floor-height boundary (it runs up the rows' vertical faces)",
                                unit="px", min=0, max=100)
    root_at: Literal["colour", "height"] = opt(
        "height", "full mode: root-edge pixels on the colour boundary or on the floor-height boundary")
    color_blur_px: int = opt(3, "full mode: box blur (reduced image) before quantisation, against sensor noise; "
                                "1 = none", unit="px", min=1, max=15)
    octree_depth: int = opt(4, "octree levels (bits per channel) of the colour codes", min=2, max=7)
    unseen_color_max_dist: float = opt(
        40.0, "a colour absent from the candidates maps to the nearest palette colour within this distance "
              "(quantisation units), else to none", min=0.0, max=500.0)
    dominant_merge_share: float = opt(
        0.15, "full mode: a palette colour covering at least this share of the dominant colour's candidates "
              "and of similar chromaticity is floor too (shadows, gradients); 0 = off", min=0.0, max=1.0)
    dominant_merge_chroma: float = opt(20.0, "full mode: chromaticity distance for that merge (quantisation units)",
                                       min=0.0, max=255.0)
    dominant_region: Literal["overlap", "largest"] = opt(
        "overlap", "which dominant-colour region to keep: the one overlapping the candidate region most, "
                   "or the largest (paper)")
    region_close_px: int = opt(1, "full mode: morphological closing of the dominant-colour region (reduced image)",
                               unit="px", min=0, max=10)
    root_slack_px: int = opt(1, "root edges: boundaries of the two regions this close in a row are common",
                             unit="px", min=0, max=10)
    guard_px: int = opt(8, "full mode: growth stays within this of the dominant region's side boundary "
                           "(reduced image; 0 = off)", unit="px", min=0, max=50)
    bridge_gaps: bool = opt(True, "full mode: bridge breaks in the Canny edge along the fitted edge line")
    edge_band_px: float = opt(6.0, "full mode: edge pixels farther than this from their edge's robust line are "
                                   "dropped (growth that ran off along a bag joint or a leaf); 0 = keep all",
                              unit="px", min=0.0, max=100.0)
    root_pixels_as_edges: bool = opt(True, "full mode: the root-edge pixels themselves join the grown edge "
                                           "(where Canny misses a low-contrast edge)")
    boundary_fill: bool = opt(True, "full mode: rows without a Canny edge pixel take the dominant-colour region's "
                                    "boundary pixel near the edge line")
    candidates_in_region: bool = opt(True, "full mode: the corridor-candidate map is every floor-height piece of "
                                           "the dominant colour inside the dominant-colour region, not only the "
                                           "largest (depth holes split it)")
    candidate_piece_share: float = opt(0.2, "full mode: with candidates_in_region, pieces smaller than this share "
                                            "of the largest are dropped (floor seen through gaps in the rows)",
                                       min=0.0, max=1.0)
    block_min_height_m: float = opt(0.05, "full mode: only what stands higher than this above the floor blocks the "
                                          "corridor (weeds, a hose, debris lying on the floor do not)",
                                    unit="m", min=0.0, max=2.0)
    obstacle_lookahead_m: float = opt(2.5, "full mode: something filling the corridor this close ahead is an "
                                           "obstacle (no corridor to follow), even where the edges end before it; "
                                           "0: off", unit="m", min=0.0, max=10.0)
    obstacle_share: float = opt(0.6, "full mode: a cross-section of the corridor this much above the floor is "
                                     "blocked (two in a row: an obstacle)", min=0.05, max=1.0)
    foot_points: bool = opt(True, "full mode: move each edge onto the foot of the rows' faces: face points just "
                                  "outward of the floor region, dropped onto the floor plane (depth)")
    foot_max_height_m: float = opt(0.12, "full mode: face points up to this height above the floor give foot points",
                                   unit="m", min=0.01, max=2.0)
    foot_fallback: bool = opt(True, "full mode: a side without a Canny edge line takes the line of its foot "
                                    "points alone (depth), when they are straight enough")
    foot_fallback_inliers: float = opt(0.5, "full mode: foot_fallback needs this share of the side's foot points "
                                            "on one line", min=0.0, max=1.0)
    extend_edges: bool = opt(True, "full mode: each edge takes the Canny pixels right on its line beyond the "
                                   "pixels found, up to the horizon and down to the image's bottom")
    extend_tolerance_px: float = opt(1.5, "full mode: extend_edges takes Canny pixels this close to the line",
                                     unit="px", min=0.0, max=10.0)
    extend_horizon_gap_px: float = opt(12.0, "full mode: extend_edges stops this far below the horizon (both edges "
                                             "meet there)", unit="px", min=0.0, max=200.0)
    foot_band_px: float = opt(12.0, "full mode: foot points within this of the edge line are its candidates",
                              unit="px", min=1.0, max=100.0)
    refine_edges: bool = opt(True, "full mode: move each edge, row by row, onto the colour step where the floor "
                                   "begins (near its line) and refit the line there")
    refine_window_px: int = opt(6, "full mode: edge refinement searches this far either side of the edge line",
                                unit="px", min=1, max=50)
    refine_min_step: float = opt(6.0, "full mode: a row's floor colour step must be at least this "
                                      "(quantisation units) to be an edge pixel", min=0.0, max=500.0)
    bridge_tolerance_px: float = opt(2.5, "edge line fit: inlier distance and re-seeding band", unit="px",
                                     min=0.5, max=20.0)
    work_scale: Literal[1, 2] = opt(2, "stages 1-6 run on the image reduced by this factor")
    min_candidates: int = opt(300, "fewer corridor candidates (reduced image) than this: no corridor",
                              min=1, max=1_000_000)
    min_root_pixels: int = opt(4, "an edge needs at least this many root-edge pixels (reduced image)",
                               min=1, max=100_000)
    min_edge_pixels: int = opt(30, "an edge needs at least this many final pixels", min=2, max=100_000)
    min_inlier_ratio: float = opt(0.3, "an edge's line fit needs this fraction of its pixels as inliers",
                                  min=0.0, max=1.0)
    verify: bool = opt(True, "full mode: verify every proposed edge pair in the floor plane (on the floor, "
                             "parallel, width in range, one material inside, different outside) and steer only "
                             "by the best verified pair")
    verify_line_height_m: float = opt(0.06, "full mode: an edge line's points must stand within this of the "
                                            "floor plane", unit="m", min=0.005, max=0.5)
    verify_min_on_floor: float = opt(0.6, "full mode: share of an edge line's depth-valid points on the floor "
                                          "for it to be an edge", min=0.0, max=1.0)
    verify_max_angle_deg: float = opt(5.0, "full mode: the two edges of a pair meet at most this angle on the "
                                           "floor", unit="deg", min=0.1, max=45.0)
    verify_min_score: float = opt(0.2, "full mode: a pair scoring below this is not a corridor (no edges)",
                                  min=0.0, max=1.0)
    floor_segments: bool = opt(True, "full mode: long straight Canny segments on the floor are edge proposals "
                                     "(material changes at floor height)")
    chroma_segments: bool = opt(True, "full mode: where no pair of the lines found so far verifies, long "
                                      "straight edges of the chromaticity (Lab a and b) on the floor are "
                                      "proposals too (two materials of one brightness)")
    material_lines: bool = opt(True, "full mode: the side boundaries of the floor of the corridor's own material, "
                                     "read where the robot stands, are edge proposals")
    width_search_m: float = opt(0.04, "full mode: where no pair verifies and the steering remembers the "
                                      "corridor's width, the floor lines parallel to the strongest edges that "
                                      "far away (within this) with an image edge along them are proposals; 0 "
                                      "turns it off", unit="m", min=0.0, max=0.5)
    mount_drift_deg: float = opt(1.0, "full mode: where this frame's floor differs from the calibrated mount by "
                                      "more than this in tilt or roll, this frame's floor is used", unit="deg",
                                 min=0.0, max=45.0)
    mount_drift_m: float = opt(0.03, "full mode: the same for the mount height", unit="m", min=0.0, max=1.0)
    colour_cast_deadband: float = opt(0.06, "full mode: a colour cast of the light or the camera (read from the "
                                            "brightest near-neutral surfaces above the horizon: a channel this "
                                            "share off their mean) up to this is left alone; beyond it the cast "
                                            "is taken out of the frame before any colour is read; 0 turns it off",
                                      min=0.0, max=0.5)


@dataclass(frozen=True)
class SteeringConfig:
    corridor_width_min_m: float = opt(0.4, "narrowest plausible corridor", unit="m", min=0.05, max=10.0)
    corridor_width_max_m: float = opt(1.6, "widest plausible corridor", unit="m", min=0.1, max=20.0)
    min_edge_length_m: float = opt(0.5, "an edge shorter than this on the floor lowers confidence", unit="m",
                                   min=0.0, max=20.0)
    filter: bool = opt(True, "temporal filtering across the frames of a sequence")
    hold_frames: int = opt(5, "frames a filtered estimate is held over a dropout", min=0, max=300)
    gate_heading_deg: float = opt(15.0, "a jump larger than this in heading is an outlier", unit="deg",
                                  min=0.1, max=180.0)
    gate_offset_m: float = opt(0.25, "a jump larger than this in offset is an outlier", unit="m",
                               min=0.001, max=10.0)
    continuity_heading_deg: float = opt(4.0, "a change in heading up to this from the track is the same view "
                                              "moving on (smoothed into the track); beyond it, and within the "
                                              "outlier gate, the view changed and the track restarts on the frame",
                                        unit="deg", min=0.1, max=180.0)
    continuity_offset_m: float = opt(0.10, "a change in offset up to this from the track is the same view moving on",
                                     unit="m", min=0.001, max=10.0)
    width_jump_m: float = opt(0.2, "a frame whose corridor width differs by this much from the width the "
                                   "track's frames measured has its confidence halved (less: lowered with "
                                   "the square of the difference); 0 turns it off", unit="m", min=0.0, max=10.0)
    width_memory_confidence: float = opt(0.5, "the confidence from which a frame's corridor width is remembered "
                                              "for width_jump_m (the default threshold; not min_confidence, so "
                                              "that a frame's confidence does not depend on the threshold that "
                                              "reads it)", min=0.0, max=1.0)
    track_carry: float = opt(0.8, "a frame that agrees with a confirmed track (within the continuity limits) "
                                  "keeps at least this share of the previous frame's confidence (times the "
                                  "track's support and the closeness of the agreement); 0 turns it off",
                             min=0.0, max=1.0)
    max_direction_diff_deg: float = opt(12.0, "left and right edges differing more than this in direction "
                                              "are not a corridor", unit="deg", min=0.5, max=90.0)
    max_corridor_blocked: float = opt(0.15, "largest share of the area between the two edges whose depth stands "
                                            "above the floor (an obstacle, a wall, a row head: no corridor)",
                                      min=0.0, max=1.0)
    min_confidence: float = opt(0.5, "an estimate below this confidence is reported as not detected (replay's "
                                     "'detected': well enough to steer by); the daemon's min_confidence is the "
                                     "same by default, so replay's detected frames are those the robot drives on",
                                min=0.0, max=1.0)
    filter_alpha: float = opt(0.7, "alpha-beta filter: position gain (1 = no smoothing)", min=0.01, max=1.0)
    filter_beta: float = opt(0.1, "alpha-beta filter: rate gain", min=0.0, max=1.0)
    outlier_reset_frames: int = opt(3, "consecutive gated outliers after which the filter restarts",
                                    min=1, max=1000)
    track_support_frames: int = opt(2, "consecutive frames that agreed with the track before a frame that "
                                       "disagrees with it loses confidence for it (a track no frame has "
                                       "confirmed yet says nothing against the next frame: it restarts on it)",
                                    min=0, max=1000)
    gate_heading_rate_deg_s: float = opt(30.0, "the heading gate widens by this much per second since the last "
                                              "frame (what the robot can turn meanwhile)", unit="deg/s",
                                         min=0.0, max=3600.0)
    gate_offset_rate_m_s: float = opt(0.3, "the offset gate widens by this much per second since the last frame",
                                      unit="m/s", min=0.0, max=100.0)


@dataclass(frozen=True)
class DaemonConfig:
    min_confidence: float = opt(0.5, "below this the robot is sent STOP(low confidence); the reliability "
                                     "table of docs/accuracy.md gives the wrong-steer rate above each threshold "
                                     "on each held-out round", min=0.0, max=1.0)
    lost_after_frames: int = opt(15, "frames without a detection before STOP(corridor lost)", min=1, max=10000)
    speed_max_mm_s: int = opt(400, "forward speed limit at full confidence", unit="mm/s", min=0, max=65535)
    speed_min_mm_s: int = opt(100, "forward speed limit at min_confidence", unit="mm/s", min=0, max=65535)
    status_interval_s: float = opt(5.0, "period of the status line on stderr", unit="s", min=0.1, max=3600.0)
    opencv_threads: int = opt(1, "OpenCV's worker threads for the detector (cv2.setNumThreads; 0: OpenCV's "
                                 "default, one per core). 1, as replay, eval and bench_detect run it: the "
                                 "capture thread needs a core too (docs/performance.md)", min=0, max=64)


@dataclass(frozen=True)
class LoggingConfig:
    level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = opt("INFO", "log level of the daemon")


@dataclass(frozen=True)
class TelemetryConfig:
    """What a run publishes for Foxglove (shared/specs/telemetry.md, section 2; docs/telemetry.md)."""

    mcap: str = opt("", "write the run's channels to this MCAP file (empty = no file)")
    mcap_max_mb: float = opt(500.0, "the daemon starts a new MCAP file (NAME-001.mcap, ...) past this size",
                             unit="MB", min=1.0, max=1_000_000.0)
    mcap_min_free_mb: float = opt(100.0, "MCAP logging stops (with a warning) when the disk has less free space "
                                         "than this; the robot never stops for it", unit="MB", min=0.0,
                                  max=1_000_000.0)
    live: str = opt("", "serve the channels live to Foxglove on [HOST:]PORT (empty = off; host default "
                        "127.0.0.1, anything else is an explicit choice)")
    jpeg_quality: int = opt(80, "JPEG quality of /camera/color/compressed", min=10, max=100)
    depth: bool = opt(False, "also publish /camera/depth (16UC1 millimetres; large)")
    floor: bool = opt(True, "also publish /corridor/floor (the edges in the floor frame, for the 3D panel)")
    queue_frames: int = opt(4, "frames waiting for the telemetry encoder; more are dropped (and counted)",
                            min=1, max=1000)
    client_backlog: int = opt(64, "messages buffered per live client; the oldest are dropped for a slow client",
                              min=4, max=100_000)


@dataclass(frozen=True)
class Config:
    capture: CaptureConfig = section(CaptureConfig, "where RGB-D frames come from")
    sensor: SensorConfig = section(SensorConfig, "the Kinect and its mount")
    serial: SerialConfig = section(SerialConfig, "the motor-controller link (shared/specs/motor-link.md)")
    detect: DetectConfig = section(DetectConfig, "corridor edge detection (Qiu & Meng 2015)")
    steering: SteeringConfig = section(SteeringConfig, "heading/offset estimate, confidence, temporal filter")
    daemon: DaemonConfig = section(DaemonConfig, "the navigation loop's safety policy")
    logging: LoggingConfig = section(LoggingConfig, "logging")
    telemetry: TelemetryConfig = section(TelemetryConfig, "MCAP log and live Foxglove view of a run")

    def replace(self, **changes: Any) -> "Config":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _cross_checks(cfg: Config, source: str) -> None:
    d = cfg.detect
    if d.depth_min_m >= d.depth_max_m:
        raise ConfigError(source, "detect.depth_min_m", f"must be below detect.depth_max_m ({d.depth_max_m})")
    if d.median_ksize % 2 == 0:
        raise ConfigError(source, "detect.median_ksize", f"must be odd, got {d.median_ksize}")
    if d.canny_low > d.canny_high:
        raise ConfigError(source, "detect.canny_low", f"must not exceed detect.canny_high ({d.canny_high})")
    s = cfg.steering
    if s.corridor_width_min_m >= s.corridor_width_max_m:
        raise ConfigError(source, "steering.corridor_width_min_m",
                          f"must be below steering.corridor_width_max_m ({s.corridor_width_max_m})")
    if cfg.daemon.speed_min_mm_s > cfg.daemon.speed_max_mm_s:
        raise ConfigError(source, "daemon.speed_min_mm_s",
                          f"must not exceed daemon.speed_max_mm_s ({cfg.daemon.speed_max_mm_s})")
    if cfg.capture.reopen_initial_s > cfg.capture.reopen_max_s:
        raise ConfigError(source, "capture.reopen_initial_s", "must not exceed capture.reopen_max_s")
    if cfg.capture.sim.width * 3 != cfg.capture.sim.height * 4:
        raise ConfigError(source, "capture.sim.width", f"with capture.sim.height must be 4:3 (the Kinect's), got "
                                                       f"{cfg.capture.sim.width}x{cfg.capture.sim.height}")
    if cfg.serial.reconnect_initial_s > cfg.serial.reconnect_max_s:
        raise ConfigError(source, "serial.reconnect_initial_s", "must not exceed serial.reconnect_max_s")
    if cfg.telemetry.live:
        from kinect_nav.telemetry import parse_live

        parse_live(cfg.telemetry.live, source, "telemetry.live")


# --------------------------------------------------------------------------- validation

def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is typing.Union:
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    return {bool: "a boolean (true/false)", int: "an integer", float: "a number", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _coerce(value: Any, tp: Any, source: str, key: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    if origin is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], source, key, meta)
    if origin is Literal:
        choices = typing.get_args(tp)
        for c in choices:
            if value == c and type(value) in (type(c), int, float) and not isinstance(value, bool):
                return c
            if value == c and isinstance(c, str):
                return c
        hint = ""
        if isinstance(value, str):
            close = difflib.get_close_matches(value, [str(c) for c in choices], n=1)
            if close:
                hint = f" (did you mean {close[0]!r}?)"
        raise ConfigError(source, key, f"must be {_type_name(tp)}, got {value!r}{hint}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"must be a boolean (true/false), got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(source, key, f"must be an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"must be a number, got {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(source, key, f"must be a finite number, got {value!r}")
    elif tp is str:
        if value is None:
            value = ""
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise ConfigError(source, key, f"must be a string, got {value!r}")
        value = str(value)
    lo, hi = meta.get("min"), meta.get("max")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if lo is not None and (value < lo or (meta.get("min_exclusive") and value == lo)):
        raise ConfigError(source, key, f"{value}{unit} is out of range [{lo}, {hi}]{unit}")
    if hi is not None and value > hi:
        raise ConfigError(source, key, f"{value}{unit} is out of range [{lo}, {hi}]{unit}")
    return value


def _build(cls: type, data: Any, source: str, prefix: str) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(source, prefix or "(top level)", f"must be a mapping of keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            path = f"{prefix}.{key}" if prefix else str(key)
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f" (did you mean {(prefix + '.' if prefix else '') + close[0]!r}?)" if close else ""
            raise ConfigError(source, path, f"unknown key{hint}")
    kwargs = {}
    for name, f in fields.items():
        path = f"{prefix}.{name}" if prefix else name
        tp = hints[name]
        if f.metadata.get("section"):
            kwargs[name] = _build(tp, data.get(name), source, path)
        elif name in data:
            kwargs[name] = _coerce(data[name], tp, source, path, dict(f.metadata))
    return cls(**kwargs)


def _parse_override(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise ConfigError("--set", text, "expected KEY.PATH=VALUE")
    key, _, raw = text.partition("=")
    key = key.strip()
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key, value


def _apply_override(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ConfigError("--set", key, f"{p!r} is not a section")
        node = child
    node[parts[-1]] = value


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file, translating every failure into a one-line ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ConfigError(str(p), "", "no such file") from exc
    except IsADirectoryError as exc:
        raise ConfigError(str(p), "", "is a directory, not a YAML file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "", f"cannot be read ({exc})") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(unknown place)"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(str(p), where, f"malformed YAML: {problem}") from exc


def config_from_dict(data: Any, source: str = "<dict>") -> Config:
    cfg = _build(Config, data, source, "")
    _cross_checks(cfg, source)
    return cfg


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Load, override and validate a configuration.  ``path=None``: the defaults."""
    source = str(path) if path else "<defaults>"
    data: Any = read_yaml(path) if path else {}
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(source, "(top level)", f"must be a mapping of sections, got {type(data).__name__}")
    data = _deep_copy(data)
    for text in overrides:
        key, value = _parse_override(text)
        _apply_override(data, key, value)
    if overrides:
        source = f"{source} (with --set)"
    return config_from_dict(data, source)


def _deep_copy(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: _deep_copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deep_copy(v) for v in data]
    return data


def describe(cls: type = Config, prefix: str = "") -> list[tuple[str, Any, dict]]:
    """(key path, default, metadata) for every leaf key, in schema order."""
    out = []
    for f in dataclasses.fields(cls):
        path = f"{prefix}.{f.name}" if prefix else f.name
        if f.metadata.get("section"):
            out.extend(describe(typing.get_type_hints(cls)[f.name], path))
        else:
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out.append((path, default, dict(f.metadata)))
    return out


def dump_yaml(cfg: Config) -> str:
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False, default_flow_style=False)


def template() -> str:
    """The commented default configuration (what config/default.yaml holds)."""
    lines = ["# kinect-nav configuration: every key, with its meaning, unit and default.",
             "# Values here are the built-in defaults (the paper's where it gives one).",
             "# Regenerate with:  kinect-nav config template > config/default.yaml",
             "# Validate a file with:  kinect-nav config check FILE",
             "# Override one key on any command with:  --set section.key=value"]

    def emit(cls: type, indent: int) -> None:
        hints = typing.get_type_hints(cls)
        pad = "  " * indent
        for f in dataclasses.fields(cls):
            if f.metadata.get("section"):
                lines.extend(["", f"{pad}# {f.metadata['help']}", f"{pad}{f.name}:"])
                emit(hints[f.name], indent + 1)
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            m = f.metadata
            extra = [m["unit"]] if m.get("unit") else []
            if m.get("min") is not None or m.get("max") is not None:
                extra.append(f"range {m.get('min')}..{m.get('max')}")
            if typing.get_origin(hints[f.name]) is Literal:
                extra.append("one of " + ", ".join(str(a) for a in typing.get_args(hints[f.name])))
            tail = f" [{'; '.join(extra)}]" if extra else ""
            lines.append(f"{pad}# {m['help']}{tail}")
            value = yaml.safe_dump({f.name: default}, default_flow_style=True, width=10_000).strip()[1:-1]
            lines.append(f"{pad}{value}")

    emit(Config, 0)
    return "\n".join(lines) + "\n"
