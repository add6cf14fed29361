"""Smartphone pedestrian dead reckoning (PDR) for CLIPS (Noh, Yamaguchi & Lee, Section IV-C).

Recordings in, trajectories and displacement events out.  Conventions throughout:
time ``t_s`` in seconds on the recording's own clock, SI units (m/s², rad/s, µT, hPa),
x east, y north, heading clockwise from north (radians inside, degrees at files and screens).

This package imports neither ``profiler_app`` nor ``clips_fusion``.
"""

__version__ = "0.1.0"
