from kinect_nav.cli import run

run()
