"""The CLIPS engine (Noh, Yamaguchi & Lee): floor-plan grid, simulated path-loss map, feasible
coordinates by RSS matching (Algorithm 1), grid candidate elimination by dead reckoning, location
sharing, the paper's simulator and metrics, and the ``clips`` command line."""

__version__ = "0.1.0"
