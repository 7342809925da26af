# kinect-nav on the bench: a recording replayed in real time against the mock
# controller on a pseudo-terminal (what `make run` does).  Only the keys that
# differ from config/default.yaml are here, plus backend and realtime, which
# are the defaults but say what this file is about.
#
#   kinect-nav mock-controller --pty                  # prints "PTY /dev/pts/N"
#   kinect-nav run --config config/bench.yaml \
#       --set capture.path=demo/drive --set serial.port=/dev/pts/N

capture:
  backend: files          # frames from a recording directory (TUM or fakenect layout)
  path: demo/drive        # the demo's synthetic drive; override with --set capture.path=...
  realtime: true          # paced by the recording's timestamps, newest frame wins (drops counted)
  loop: true              # start again at the end: the bench drive never ends by itself

serial:
  port: ""                # the mock controller's pty: --set serial.port=/dev/pts/N
  exclusive: false        # a pty refuses TIOCEXCL on some kernels; nobody else opens it on the bench

daemon:
  status_interval_s: 2.0  # a status line every 2 s (the robot: every 5 s)
