"""kinect-nav: greenhouse corridor navigation from a Kinect v1."""

__version__ = "0.1.0"
