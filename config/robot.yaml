# kinect-nav on the robot: /etc/kinect-nav/robot.yaml, read by the systemd unit
# (systemd/kinect-nav.service).  Only the keys that differ from
# config/default.yaml are here; validate with  kinect-nav config check FILE
# and apply a change with  systemctl reload kinect-nav  (SIGHUP).

capture:
  backend: freenect                                 # the Kinect v1 through libfreenect
  calibration: /etc/kinect-nav/calibration.yaml     # written by `kinect-nav calibrate` for this robot's mount

serial:
  port: /dev/motor-controller                       # the udev symlink (systemd/60-kinect-nav.rules)

