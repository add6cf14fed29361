"""Subcommands of ``clips``: one module each (see :mod:`clips_fusion.cli`)."""
