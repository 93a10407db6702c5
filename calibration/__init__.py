"""Camera calibration: intrinsics, FOV <-> focal length, surveyed pose, camera and station files.

This package never imports `service`; the station imports it.
"""
