#!/bin/sh
# Install kinect-nav on a robot as a systemd service (docs/daemon.md, "Install on a robot").
#
#   sudo systemd/install.sh            # from a checkout of kinect-nav
#   sudo PREFIX=/opt/kinect-nav systemd/install.sh
#
# Steps (each is idempotent; re-running upgrades in place):
#   1. Debian packages: python3-venv, libfreenect0.5 (Kinect via libusb), libusb-1.0-0
#   2. system user and group kinect-nav, member of dialout (serial) and plugdev (Kinect)
#   3. a venv under $PREFIX/venv with kinect-nav installed (not editable), docs under $PREFIX/docs
#   4. /etc/kinect-nav/robot.yaml (kept if present) and calibration.yaml (if you have one in ./calibration.yaml)
#   5. the unit /etc/systemd/system/kinect-nav.service, the rules /etc/udev/rules.d/60-kinect-nav.rules
#   6. systemctl daemon-reload, udevadm control --reload, udevadm trigger
# Then: edit /etc/udev/rules.d/60-kinect-nav.rules for /dev/motor-controller, and
#   systemctl enable --now kinect-nav ; journalctl -u kinect-nav -f
set -eu

PREFIX=${PREFIX:-/opt/kinect-nav}
ETC=${ETC:-/etc/kinect-nav}
SRC=$(cd "$(dirname "$0")/.." && pwd)
USER_NAME=kinect-nav

if [ "$(id -u)" -ne 0 ]; then
    echo "install.sh: must run as root (sudo $0)" >&2
    exit 1
fi

echo "==> 1/6 packages"
if command -v apt-get >/dev/null 2>&1; then
    apt-get install -y --no-install-recommends python3-venv libfreenect0.5 libusb-1.0-0
else
    echo "    (no apt-get: install python3-venv, libfreenect and libusb-1.0 yourself)"
fi

echo "==> 2/6 user $USER_NAME"
getent group plugdev >/dev/null || groupadd --system plugdev
getent group dialout >/dev/null || groupadd --system dialout
if ! id "$USER_NAME" >/dev/null 2>&1; then
    useradd --system --user-group --home-dir /var/lib/kinect-nav --no-create-home \
        --shell /usr/sbin/nologin --comment "kinect-nav navigation daemon" "$USER_NAME"
fi
usermod -a -G dialout,plugdev "$USER_NAME"

echo "==> 3/6 venv in $PREFIX/venv"
install -d -m 0755 "$PREFIX" "$PREFIX/docs"
[ -x "$PREFIX/venv/bin/python" ] || python3 -m venv "$PREFIX/venv"
"$PREFIX/venv/bin/python" -m pip install --quiet --upgrade pip
"$PREFIX/venv/bin/python" -m pip install --quiet "$SRC"
cp -r "$SRC/docs/." "$PREFIX/docs/"

echo "==> 4/6 configuration in $ETC"
install -d -m 0755 "$ETC"
if [ -e "$ETC/robot.yaml" ]; then
    echo "    $ETC/robot.yaml exists: kept (the new one is $ETC/robot.yaml.dist)"
    install -m 0644 "$SRC/config/robot.yaml" "$ETC/robot.yaml.dist"
else
    install -m 0644 "$SRC/config/robot.yaml" "$ETC/robot.yaml"
fi
if [ -e "$SRC/calibration.yaml" ] && [ ! -e "$ETC/calibration.yaml" ]; then
    install -m 0644 "$SRC/calibration.yaml" "$ETC/calibration.yaml"
fi
"$PREFIX/venv/bin/kinect-nav" config check "$ETC/robot.yaml"

echo "==> 5/6 unit and udev rules"
install -m 0644 "$SRC/systemd/kinect-nav.service" /etc/systemd/system/kinect-nav.service
install -m 0644 "$SRC/systemd/60-kinect-nav.rules" /etc/udev/rules.d/60-kinect-nav.rules
systemd-analyze verify /etc/systemd/system/kinect-nav.service

echo "==> 6/6 reload systemd and udev"
systemctl daemon-reload
udevadm control --reload
udevadm trigger --subsystem-match=usb --subsystem-match=tty --subsystem-match=usb-serial

cat <<MSG
Installed.  Next:
  1. set up /dev/motor-controller in /etc/udev/rules.d/60-kinect-nav.rules (see the comments), then
     udevadm control --reload && udevadm trigger
  2. calibrate the mount (kinect-nav calibrate) into $ETC/calibration.yaml
  3. systemctl enable --now kinect-nav
  4. journalctl -u kinect-nav -f        (one status line every daemon.status_interval_s)
MSG
