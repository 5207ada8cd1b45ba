"""Video front end: marker detection and tracking, camera calibration, synthetic footage.

Tracks stay in raw (distorted) pixels; the config's ``[camera]`` distortion is removed later,
in :func:`posefit.pipeline.prepare_tracks`, before any solve.
"""
