"""Terminal app for creating and trying per-user stride profiles (``clips profile``).

All maths comes from :mod:`pdr`; this package is an edge (Textual, files, threads).
"""

from .app import ProfilerApp, run

__all__ = ["ProfilerApp", "run"]
