# kinect-nav configuration: every key, with its meaning, unit and default.
# Values here are the built-in defaults (the paper's where it gives one).
# Regenerate with:  kinect-nav config template > config/default.yaml
# Validate a file with:  kinect-nav config check FILE
# Override one key on any command with:  --set section.key=value

# where RGB-D frames come from
capture:
  # where frames come from: files (a recording), freenect (Kinect v1 via libfreenect), openni2, sim (a synthetic row rendered from the simulated robot's pose, kinect-nav sim) [one of files, freenect, openni2, sim]
  backend: files
  # files backend: the recording directory (TUM or fakenect layout)
  path: ''
  # files backend: pace frames by the recording's timestamps (false: as fast as possible)
  realtime: true
  # files backend: start again at the end of the recording
  loop: false
  # freenect: device index (empty = 0); openni2: device URI (empty = first device)
  device: ''
  # longest wait for one frame before the camera counts as failing [s; range 0.01..60.0]
  timeout_s: 1.0
  # first wait before reopening a lost camera [s; range 0.01..60.0]
  reopen_initial_s: 0.5
  # longest wait between reopen attempts (doubling back-off) [s; range 0.01..600.0]
  reopen_max_s: 5.0
  # calibration.yaml for a live sensor (intrinsics, depth_to_color, mount); empty = the default Kinect v1 calibration and sensor.mount
  calibration: ''
  # files backend, ROS bag: the colour topic (empty = chosen by type)
  rgb_topic: ''
  # files backend, ROS bag: the depth topic (empty = chosen by type, registered depth preferred)
  depth_topic: ''
  # files backend, ROS bag: the colour camera's CameraInfo topic (empty = chosen automatically)
  info_topic: ''

  # sim backend and kinect-nav sim: the simulated row, robot and clock (docs/sim.md)
  sim:
    # the synthetic scenario (kinect-nav synth --list) whose scene, mount and sensor models the simulated row uses
    scenario: paper_concrete
    # scene seed: the same seed gives the same row and the same run [range 0..2147483647]
    seed: 0
    # distance to drive from the start pose (the run's goal) [m; range 0.2..200.0]
    row_length_m: 8.0
    # the rows end (then the end wall) just past the goal: the robot must stop before the wall
    row_end: false
    # start pose: left of the centre line [m; range -1.0..1.0]
    start_offset_m: 0.08
    # start pose: turned left of the corridor direction [deg; range -45.0..45.0]
    start_yaw_deg: 5.0
    # simulated frame rate: the pose advances 1/fps of simulated time per frame [Hz; range 0.5..60.0]
    fps: 10.0
    # rendered image width (the Kinect's intrinsics scaled to it) [px; range 64..1280]
    width: 640
    # rendered image height [px; range 48..960]
    height: 480
    # robot cruise speed: it drives at min(this, the DRIVE's speed limit) [m/s; range 0.0..3.0]
    speed_m_s: 0.4
    # steering law: yaw rate per radian of DRIVE heading [1/s; range 0.0..50.0]
    gain_heading: 1.5
    # steering law: yaw rate per metre of DRIVE offset [rad/(m s); range 0.0..50.0]
    gain_offset: 2.0
    # steering law: the yaw rate is clipped to +- this [deg/s; range 0.1..360.0]
    max_yaw_rate_deg_s: 30.0
    # robot footprint along its heading (collision check) [m; range 0.05..5.0]
    footprint_length_m: 0.7
    # robot footprint across (collision check) [m; range 0.05..5.0]
    footprint_width_m: 0.5
    # the camera ahead of the footprint's front edge (negative: behind it) [m; range -5.0..5.0]
    camera_ahead_m: 0.0
    # motion model: the point the robot turns about (a differential drive's axle midpoint) this far behind the camera, along the heading; 0: it turns about the camera, its body trailing [m; range 0.0..5.0]
    pivot_behind_camera_m: 0.0
    # a run ends once the robot has stood still this long (simulated time) [s; range 0.1..600.0]
    end_after_stop_s: 3.0
    # lock-step: longest wait (wall clock) for the command of a frame before the simulated clock goes on without it [s; range 0.05..600.0]
    step_timeout_s: 10.0
    # set by kinect-nav sim: the JSON scene description the sim capture backend renders
    world: ''
    # set by kinect-nav sim: the lock-step clock's Unix socket
    socket: ''

# the Kinect and its mount
sensor:

  # how the Kinect is mounted (calibration.yaml's mount wins on replay)
  mount:
    # optical centre above the floor [m; range 0.05..3.0]
    height_m: 0.5
    # rotation about the sensor's left axis; positive = looking down [deg; range -45.0..89.0]
    tilt_down_deg: 0.0
    # rotation about the optical axis; positive = left side raised [deg; range -45.0..45.0]
    roll_deg: 0.0

# the motor-controller link (shared/specs/motor-link.md)
serial:
  # motor controller: a device path (/dev/motor-controller), a pty path, or a pyserial URL such as loop://
  port: 'loop://'
  # serial speed [baud; range 300..12000000]
  baudrate: 115200
  # data bits [one of 5, 6, 7, 8]
  bytesize: 8
  # parity: N, E, O, M or S [one of N, E, O, M, S]
  parity: N
  # stop bits [one of 1, 1.5, 2]
  stopbits: 1
  # hardware flow control
  rtscts: false
  # open the port exclusively (refuse a second user)
  exclusive: true
  # a packet without an ACK within this counts as missed [ms; range 1.0..5000.0]
  ack_timeout_ms: 50.0
  # consecutive missed ACKs that mean the link is lost [range 1..1000]
  missed_acks_lost: 5
  # send PING when nothing was sent for this long [ms; range 10.0..250.0]
  ping_interval_ms: 100.0
  # first wait before reopening a lost port [s; range 0.01..60.0]
  reconnect_initial_s: 0.5
  # longest wait between reopen attempts (doubling back-off) [s; range 0.01..600.0]
  reconnect_max_s: 5.0

# corridor edge detection (Qiu & Meng 2015)
detect:
  # nearest depth used for 3D points (paper: 1.2 m) [m; range 0.3..10.0]
  depth_min_m: 1.2
  # farthest depth used for 3D points (paper: 3.8 m) [m; range 0.5..12.0]
  depth_max_m: 3.8
  # corridor candidates lie within this of the floor height (paper: 0.1 m) [m; range 0.005..1.0]
  floor_tolerance_m: 0.1
  # octree colour quantisation palette size (paper: 8) [range 2..64]
  palette_colors: 8
  # median filter aperture before Canny (odd) [px; range 1..15]
  median_ksize: 5
  # Canny hysteresis low threshold [range 0.0..1000.0]
  canny_low: 15.0
  # Canny hysteresis high threshold [range 0.0..2000.0]
  canny_high: 45.0
  # corresponding-edge search half-width around a root-edge pixel (paper's x) [px; range 0..50]
  column_tolerance: 3
  # full: the paper plus gap bridging and lighting robustness; paper: as published; depth_only / color_only: the baselines [one of full, paper, depth_only, color_only]
  mode: full
  # colour space of the octree quantisation: chroma (normalised rg + weak brightness, robust to shadows and exposure) or rgb (the paper's) [one of chroma, rgb]
  color_space: chroma
  # chroma space: weight of the brightness channel [range 0.0..1.0]
  brightness_weight: 0.25
  # full mode: fit this frame's floor plane to the candidates and measure heights from it with floor_fine_tolerance_m
  floor_fit: true
  # full mode: height tolerance around the fitted floor plane [m; range 0.005..1.0]
  floor_fine_tolerance_m: 0.02
  # full mode: pixels whose valid depth is off the floor are not dominant colour
  depth_veto: true
  # full mode: root edges and corresponding edges may lie this far inward of the floor-height boundary (it runs up the rows' vertical faces) [px; range 0..100]
  inward_search_px: 14
  # full mode: root-edge pixels on the colour boundary or on the floor-height boundary [one of colour, height]
  root_at: height
  # full mode: box blur (reduced image) before quantisation, against sensor noise; 1 = none [px; range 1..15]
  color_blur_px: 3
  # octree levels (bits per channel) of the colour codes [range 2..7]
  octree_depth: 4
  # a colour absent from the candidates maps to the nearest palette colour within this distance (quantisation units), else to none [range 0.0..500.0]
  unseen_color_max_dist: 40.0
  # full mode: a palette colour covering at least this share of the dominant colour's candidates and of similar chromaticity is floor too (shadows, gradients); 0 = off [range 0.0..1.0]
  dominant_merge_share: 0.15
  # full mode: chromaticity distance for that merge (quantisation units) [range 0.0..255.0]
  dominant_merge_chroma: 20.0
  # which dominant-colour region to keep: the one overlapping the candidate region most, or the largest (paper) [one of overlap, largest]
  dominant_region: overlap
  # full mode: morphological closing of the dominant-colour region (reduced image) [px; range 0..10]
  region_close_px: 1
  # root edges: boundaries of the two regions this close in a row are common [px; range 0..10]
  root_slack_px: 1
  # full mode: growth stays within this of the dominant region's side boundary (reduced image; 0 = off) [px; range 0..50]
  guard_px: 8
  # full mode: bridge breaks in the Canny edge along the fitted edge line
  bridge_gaps: true
  # full mode: edge pixels farther than this from their edge's robust line are dropped (growth that ran off along a bag joint or a leaf); 0 = keep all [px; range 0.0..100.0]
  edge_band_px: 6.0
  # full mode: the root-edge pixels themselves join the grown edge (where Canny misses a low-contrast edge)
  root_pixels_as_edges: true
  # full mode: rows without a Canny edge pixel take the dominant-colour region's boundary pixel near the edge line
  boundary_fill: true
  # full mode: the corridor-candidate map is every floor-height piece of the dominant colour inside the dominant-colour region, not only the largest (depth holes split it)
  candidates_in_region: true
  # full mode: with candidates_in_region, pieces smaller than this share of the largest are dropped (floor seen through gaps in the rows) [range 0.0..1.0]
  candidate_piece_share: 0.2
  # full mode: only what stands higher than this above the floor blocks the corridor (weeds, a hose, debris lying on the floor do not) [m; range 0.0..2.0]
  block_min_height_m: 0.05
  # full mode: something filling the corridor this close ahead is an obstacle (no corridor to follow), even where the edges end before it; 0: off [m; range 0.0..10.0]
  obstacle_lookahead_m: 2.5
  # full mode: a cross-section of the corridor this much above the floor is blocked (two in a row: an obstacle) [range 0.05..1.0]
  obstacle_share: 0.6
  # full mode: move each edge onto the foot of the rows' faces: face points just outward of the floor region, dropped onto the floor plane (depth)
  foot_points: true
  # full mode: face points up to this height above the floor give foot points [m; range 0.01..2.0]
  foot_max_height_m: 0.12
  # full mode: a side without a Canny edge line takes the line of its foot points alone (depth), when they are straight enough
  foot_fallback: true
  # full mode: foot_fallback needs this share of the side's foot points on one line [range 0.0..1.0]
  foot_fallback_inliers: 0.5
  # full mode: each edge takes the Canny pixels right on its line beyond the pixels found, up to the horizon and down to the image's bottom
  extend_edges: true
  # full mode: extend_edges takes Canny pixels this close to the line [px; range 0.0..10.0]
  extend_tolerance_px: 1.5
  # full mode: extend_edges stops this far below the horizon (both edges meet there) [px; range 0.0..200.0]
  extend_horizon_gap_px: 12.0
  # full mode: foot points within this of the edge line are its candidates [px; range 1.0..100.0]
  foot_band_px: 12.0
  # full mode: move each edge, row by row, onto the colour step where the floor begins (near its line) and refit the line there
  refine_edges: true
  # full mode: edge refinement searches this far either side of the edge line [px; range 1..50]
  refine_window_px: 6
  # full mode: a row's floor colour step must be at least this (quantisation units) to be an edge pixel [range 0.0..500.0]
  refine_min_step: 6.0
  # edge line fit: inlier distance and re-seeding band [px; range 0.5..20.0]
  bridge_tolerance_px: 2.5
  # stages 1-6 run on the image reduced by this factor [one of 1, 2]
  work_scale: 2
  # fewer corridor candidates (reduced image) than this: no corridor [range 1..1000000]
  min_candidates: 300
  # an edge needs at least this many root-edge pixels (reduced image) [range 1..100000]
  min_root_pixels: 4
  # an edge needs at least this many final pixels [range 2..100000]
  min_edge_pixels: 30
  # an edge's line fit needs this fraction of its pixels as inliers [range 0.0..1.0]
  min_inlier_ratio: 0.3
  # full mode: verify every proposed edge pair in the floor plane (on the floor, parallel, width in range, one material inside, different outside) and steer only by the best verified pair
  verify: true
  # full mode: an edge line's points must stand within this of the floor plane [m; range 0.005..0.5]
  verify_line_height_m: 0.06
  # full mode: share of an edge line's depth-valid points on the floor for it to be an edge [range 0.0..1.0]
  verify_min_on_floor: 0.6
  # full mode: the two edges of a pair meet at most this angle on the floor [deg; range 0.1..45.0]
  verify_max_angle_deg: 5.0
  # full mode: a pair scoring below this is not a corridor (no edges) [range 0.0..1.0]
  verify_min_score: 0.2
  # full mode: long straight Canny segments on the floor are edge proposals (material changes at floor height)
  floor_segments: true
  # full mode: where no pair of the lines found so far verifies, long straight edges of the chromaticity (Lab a and b) on the floor are proposals too (two materials of one brightness)
  chroma_segments: true
  # full mode: the side boundaries of the floor of the corridor's own material, read where the robot stands, are edge proposals
  material_lines: true
  # full mode: where no pair verifies and the steering remembers the corridor's width, the floor lines parallel to the strongest edges that far away (within this) with an image edge along them are proposals; 0 turns it off [m; range 0.0..0.5]
  width_search_m: 0.04
  # full mode: where this frame's floor differs from the calibrated mount by more than this in tilt or roll, this frame's floor is used [deg; range 0.0..45.0]
  mount_drift_deg: 1.0
  # full mode: the same for the mount height [m; range 0.0..1.0]
  mount_drift_m: 0.03
  # full mode: a colour cast of the light or the camera (read from the brightest near-neutral surfaces above the horizon: a channel this share off their mean) up to this is left alone; beyond it the cast is taken out of the frame before any colour is read; 0 turns it off [range 0.0..0.5]
  colour_cast_deadband: 0.06

# heading/offset estimate, confidence, temporal filter
steering:
  # narrowest plausible corridor [m; range 0.05..10.0]
  corridor_width_min_m: 0.4
  # widest plausible corridor [m; range 0.1..20.0]
  corridor_width_max_m: 1.6
  # an edge shorter than this on the floor lowers confidence [m; range 0.0..20.0]
  min_edge_length_m: 0.5
  # temporal filtering across the frames of a sequence
  filter: true
  # frames a filtered estimate is held over a dropout [range 0..300]
  hold_frames: 5
  # a jump larger than this in heading is an outlier [deg; range 0.1..180.0]
  gate_heading_deg: 15.0
  # a jump larger than this in offset is an outlier [m; range 0.001..10.0]
  gate_offset_m: 0.25
  # a change in heading up to this from the track is the same view moving on (smoothed into the track); beyond it, and within the outlier gate, the view changed and the track restarts on the frame [deg; range 0.1..180.0]
  continuity_heading_deg: 4.0
  # a change in offset up to this from the track is the same view moving on [m; range 0.001..10.0]
  continuity_offset_m: 0.1
  # a frame whose corridor width differs by this much from the width the track's frames measured has its confidence halved (less: lowered with the square of the difference); 0 turns it off [m; range 0.0..10.0]
  width_jump_m: 0.2
  # the confidence from which a frame's corridor width is remembered for width_jump_m (the default threshold; not min_confidence, so that a frame's confidence does not depend on the threshold that reads it) [range 0.0..1.0]
  width_memory_confidence: 0.5
  # a frame that agrees with a confirmed track (within the continuity limits) keeps at least this share of the previous frame's confidence (times the track's support and the closeness of the agreement); 0 turns it off [range 0.0..1.0]
  track_carry: 0.8
  # left and right edges differing more than this in direction are not a corridor [deg; range 0.5..90.0]
  max_direction_diff_deg: 12.0
  # largest share of the area between the two edges whose depth stands above the floor (an obstacle, a wall, a row head: no corridor) [range 0.0..1.0]
  max_corridor_blocked: 0.15
  # an estimate below this confidence is reported as not detected (replay's 'detected': well enough to steer by); the daemon's min_confidence is the same by default, so replay's detected frames are those the robot drives on [range 0.0..1.0]
  min_confidence: 0.5
  # alpha-beta filter: position gain (1 = no smoothing) [range 0.01..1.0]
  filter_alpha: 0.7
  # alpha-beta filter: rate gain [range 0.0..1.0]
  filter_beta: 0.1
  # consecutive gated outliers after which the filter restarts [range 1..1000]
  outlier_reset_frames: 3
  # consecutive frames that agreed with the track before a frame that disagrees with it loses confidence for it (a track no frame has confirmed yet says nothing against the next frame: it restarts on it) [range 0..1000]
  track_support_frames: 2
  # the heading gate widens by this much per second since the last frame (what the robot can turn meanwhile) [deg/s; range 0.0..3600.0]
  gate_heading_rate_deg_s: 30.0
  # the offset gate widens by this much per second since the last frame [m/s; range 0.0..100.0]
  gate_offset_rate_m_s: 0.3

# the navigation loop's safety policy
daemon:
  # below this the robot is sent STOP(low confidence); the reliability table of docs/accuracy.md gives the wrong-steer rate above each threshold on each held-out round [range 0.0..1.0]
  min_confidence: 0.5
  # frames without a detection before STOP(corridor lost) [range 1..10000]
  lost_after_frames: 15
  # forward speed limit at full confidence [mm/s; range 0..65535]
  speed_max_mm_s: 400
  # forward speed limit at min_confidence [mm/s; range 0..65535]
  speed_min_mm_s: 100
  # period of the status line on stderr [s; range 0.1..3600.0]
  status_interval_s: 5.0
  # OpenCV's worker threads for the detector (cv2.setNumThreads; 0: OpenCV's default, one per core). 1, as replay, eval and bench_detect run it: the capture thread needs a core too (docs/performance.md) [range 0..64]
  opencv_threads: 1

# logging
logging:
  # log level of the daemon [one of DEBUG, INFO, WARNING, ERROR]
  level: INFO

# MCAP log and live Foxglove view of a run
telemetry:
  # write the run's channels to this MCAP file (empty = no file)
  mcap: ''
  # the daemon starts a new MCAP file (NAME-001.mcap, ...) past this size [MB; range 1.0..1000000.0]
  mcap_max_mb: 500.0
  # MCAP logging stops (with a warning) when the disk has less free space than this; the robot never stops for it [MB; range 0.0..1000000.0]
  mcap_min_free_mb: 100.0
  # serve the channels live to Foxglove on [HOST:]PORT (empty = off; host default 127.0.0.1, anything else is an explicit choice)
  live: ''
  # JPEG quality of /camera/color/compressed [range 10..100]
  jpeg_quality: 80
  # also publish /camera/depth (16UC1 millimetres; large)
  depth: false
  # also publish /corridor/floor (the edges in the floor frame, for the 3D panel)
  floor: true
  # frames waiting for the telemetry encoder; more are dropped (and counted) [range 1..1000]
  queue_frames: 4
  # messages buffered per live client; the oldest are dropped for a slow client [range 4..100000]
  client_backlog: 64
