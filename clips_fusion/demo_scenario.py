"""The bundled synthetic scenario of ``clips demo`` (and the beacon simulator the benchmarks share).

A team walks room-to-room routes on a bundled floor plan (random room search, shortest paths along
the corridors, :mod:`clips_fusion.mobility`); the project's gait synthesizer
(:func:`pdr.synth.synthesize_walk`) turns each route into phone sensor signals with exact truth;
peer-to-peer beacons come from the RSS model plus noise.  Everything is deterministic in ``seed``.

Beacon model (Section V-B): every member broadcasts once every ``period_s`` (own random phase,
small jitter); each other member j that is recording hears sender i at

    rssi_dbm = tx_power_dbm − L(u_i, u_j) − n,    n ~ N(0, sigma_db²)

with ``L`` the path-loss map at the cells ``u`` holding the true positions; beacons below
``sensitivity_dbm`` (−95 dBm) are lost.

Recordings are written as Sensor Logger exports (``.zip`` of CSVs, unix-ns clock) and, for one
member, as an ILC path file, so the demo also exercises two loaders and the clock offsets
(``t_scenario = t_recording + offset_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from pdr.atomic import atomic_write_bytes, atomic_write_text
from pdr.formats.writers import ilc_text, sensor_logger_zip_bytes

from .scenario import BeaconLog, TruthLog, beacons_csv_text, scenario_toml_text, truth_csv_text

ROOT = Path(__file__).resolve().parents[1]
FLOORPLANS = ROOT / "recordings" / "floorplans"
DEMO_DIR = ROOT / "recordings" / "demo"
DEMO_NAMES = ("ana", "ben", "chloe", "dev", "eli", "fay")
SENSITIVITY_DBM = -95.0


@dataclass(frozen=True)
class DemoConfig:
    """Knobs of the demo scenario (units in the names)."""

    n_members: int = 5
    seed: int = 2026
    floorplan: str = "building48.txt"
    cell_m: float = 2.0
    walk_m: float = 150.0  # route length of each member
    speed_mps: tuple[float, float] = (1.1, 1.5)  # each member's speed drawn in this range
    tx_power_dbm: float = 20.0
    alpha_db: float = 10.0
    sigma_db: float = 4.0
    period_s: float = 2.0
    round_s: float = 1.0
    start_spread_s: float = 8.0  # members start up to this many seconds apart
    fs_hz: float = 50.0  # phone sensor rate
    placements: tuple[str, ...] = ("hand",)  # phone placement of member k: placements[k % len]

    def __post_init__(self):
        if not 2 <= int(self.n_members) <= len(DEMO_NAMES):
            raise ValueError(f"n_members = {self.n_members!r} must be in [2, {len(DEMO_NAMES)}]")
        if not self.walk_m >= 10:
            raise ValueError(f"walk_m = {self.walk_m!r} must be >= 10 m")


# ----------------------------------------------------------------------------- routes


def corner_points(xy_m: np.ndarray) -> np.ndarray:
    """The polyline's end points and the points where its direction changes (collinear points dropped)."""
    xy = np.asarray(xy_m, dtype=float)
    if xy.shape[0] <= 2:
        return xy.copy()
    keep = [0]
    for k in range(1, xy.shape[0] - 1):
        a, b = xy[k] - xy[keep[-1]], xy[k + 1] - xy[k]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-9 or np.dot(a, b) < 0:
            keep.append(k)
    keep.append(xy.shape[0] - 1)
    return xy[keep]


def team_routes(floorplan, n_members: int, walk_m: float, rng: np.random.Generator) -> list[np.ndarray]:
    """Room-to-room routes (corner waypoints, metres) of ``walk_m`` each from distinct random cells."""
    from .mobility import PathPlanner, find_rooms, rrsm_walk

    rooms = find_rooms(floorplan)
    planner = PathPlanner(floorplan)
    n_ticks = int(math.ceil(walk_m / floorplan.cell_m))
    starts = rng.choice(floorplan.n_accessible, size=n_members, replace=False)
    routes = []
    for s in starts:
        cells = rrsm_walk(floorplan, rooms, n_ticks, rng, start=int(s), planner=planner)
        routes.append(corner_points(floorplan.cell_xy_m[cells]))
    return routes


# ----------------------------------------------------------------------------- beacons


def nearest_cells(floorplan, xy_m: np.ndarray) -> np.ndarray:
    """Cell index holding each point; the nearest accessible cell centre where that cell is not accessible."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    idx = floorplan.cell_index_at_xy(xy)
    off = np.flatnonzero(idx < 0)
    if off.size:
        c = floorplan.cell_xy_m
        d2 = ((xy[off, None, :] - c[None, :, :]) ** 2).sum(-1)
        idx[off] = np.argmin(d2, axis=1)
    return idx


def simulate_beacons(
    tracks: Mapping[str, tuple[np.ndarray, np.ndarray]],
    floorplan,
    rssmap,
    rng: np.random.Generator,
    *,
    tx_power_dbm: float = 20.0,
    sigma_db: float = 4.0,
    period_s: float = 2.0,
    burst_s: float = 0.3,
    sensitivity_dbm: float = SENSITIVITY_DBM,
) -> BeaconLog:
    """Peer-to-peer beacons from true tracks: ``rssi = tx_power_dbm − L(u_i, u_j) − N(0, σ²)``.

    Beaconing runs in rounds (the scan of Fig. 1c): every ``period_s`` each present member
    broadcasts once at a uniformly random moment of a ``burst_s`` window, and every other present
    member hears it unless the RSSI is below ``sensitivity_dbm``.

    Parameters
    ----------
    tracks : mapping name -> (t_s (n,), xy_m (n, 2))
        True positions on the scenario clock; a member is present between its first and last time.
    floorplan, rssmap
        The grid and its path-loss map ``L`` (``rssmap.pathloss_db(u, v)``); positions are mapped
        to the cells holding them (the nearest accessible cell just off the grid).
    rng : numpy.random.Generator
    tx_power_dbm, sigma_db, period_s, burst_s, sensitivity_dbm
        Transmit power (dBm), shadowing σ (dB), round period (s), round window (s), receiver
        sensitivity (dBm).
    """
    if not (sigma_db >= 0 and period_s > 0 and 0 <= burst_s < period_s):
        raise ValueError(
            f"need sigma_db >= 0 (got {sigma_db!r}), period_s > 0 (got {period_s!r}) and 0 <= burst_s < period_s (got {burst_s!r})"
        )
    names = list(tracks)
    if not names:
        return BeaconLog([], np.zeros(0, dtype=object), np.zeros(0, dtype=object), [])
    t_lo = min(float(tracks[n][0][0]) for n in names)
    t_hi = max(float(tracks[n][0][-1]) for n in names)
    round_t = np.arange(t_lo + float(rng.uniform(0, period_s)), t_hi, period_s)
    send = {n: round_t + rng.uniform(0, burst_s, round_t.size) for n in names}
    rows_t, rows_r, rows_s, rows_v = [], [], [], []
    for i in names:
        ti = tracks[i][0]
        t_send = send[i][(send[i] >= ti[0]) & (send[i] <= ti[-1])]
        if t_send.size == 0:
            continue
        u = nearest_cells(floorplan, _interp_xy(tracks[i], t_send))
        for j in names:
            if j == i:
                continue
            tj = tracks[j][0]
            sel = (t_send >= tj[0]) & (t_send <= tj[-1])
            if not sel.any():
                continue
            v = nearest_cells(floorplan, _interp_xy(tracks[j], t_send[sel]))
            pl = np.asarray(rssmap.pathloss_db(u[sel], v), dtype=float)
            rssi = tx_power_dbm - pl - rng.normal(0.0, sigma_db, pl.size)
            ok = rssi >= sensitivity_dbm
            rows_t.append(t_send[sel][ok])
            rows_r += [j] * int(ok.sum())
            rows_s += [i] * int(ok.sum())
            rows_v.append(rssi[ok])
    t = np.concatenate(rows_t) if rows_t else np.zeros(0)
    v = np.concatenate(rows_v) if rows_v else np.zeros(0)
    return BeaconLog(t, np.array(rows_r, dtype=object), np.array(rows_s, dtype=object), np.round(v, 1))


def _interp_xy(track: tuple[np.ndarray, np.ndarray], t_s: np.ndarray) -> np.ndarray:
    tt, xy = track
    return np.column_stack([np.interp(t_s, tt, xy[:, 0]), np.interp(t_s, tt, xy[:, 1])])


# ----------------------------------------------------------------------------- recording files


# Member recordings are written by pdr.formats.writers (the same writers the round-trip tests check);
# the demo keeps them lean: no uncalibrated or Wi-Fi records.


# ----------------------------------------------------------------------------- the scenario


def build_demo_scenario(folder: str | Path, config: DemoConfig | None = None, progress=None) -> Path:
    """Write the demo scenario folder (scenario.toml, floor plan, recordings, beacons, truth).

    Files are written atomically one by one; the folder is returned.  Deterministic in
    ``config.seed`` (same inputs, same bytes).
    """
    from pdr.synth import synthesize_walk

    from .floorplan import parse_text_grid
    from .rssmap import cached_rssmap

    cfg = config or DemoConfig()
    folder = Path(folder)
    say = progress or (lambda msg: None)
    rng = np.random.default_rng(cfg.seed)
    plan_src = FLOORPLANS / cfg.floorplan
    fp = parse_text_grid(plan_src.read_text(encoding="utf-8"), cell_m=cfg.cell_m, name=plan_src.stem, path=plan_src)
    atomic_write_text(folder / "floorplan.txt", plan_src.read_text(encoding="utf-8"))
    say("routes")
    routes = team_routes(fp, cfg.n_members, cfg.walk_m, rng)
    names = DEMO_NAMES[: cfg.n_members]
    members, tracks = [], {}
    truth_t, truth_m, truth_xy = [], [], []
    for k, (name, route) in enumerate(zip(names, routes)):
        say(f"gait of {name}")
        speed = float(rng.uniform(*cfg.speed_mps))
        t0_rec = 1.765e9 + 3600.0 * k + float(rng.uniform(0, 60))  # each phone has its own unix clock
        start = float(rng.uniform(0, cfg.start_spread_s))
        walk = _synthesize(synthesize_walk, route, speed, cfg.placements[k % len(cfg.placements)], cfg.seed * 100 + k, t0_rec, cfg.fs_hz)
        offset = start - t0_rec
        tt = np.asarray(walk.truth_t_s, dtype=float) + offset
        xy = np.asarray(walk.truth_xy_m, dtype=float)
        tracks[name] = (tt, xy)
        keep = _thin(tt, 0.5)
        truth_t.append(tt[keep])
        truth_m += [name] * int(keep.size)
        truth_xy.append(xy[keep])
        if k == 1:
            rel = f"members/{name}.txt"
            atomic_write_text(folder / rel, ilc_text(walk.recording, extra_records=False))
        else:
            rel = f"members/{name}.zip"
            atomic_write_bytes(folder / rel, sensor_logger_zip_bytes(walk.recording))
        members.append({"name": name, "recording": rel, "offset_s": round(offset, 6)})
    say("beacons")
    rssmap = cached_rssmap(fp)
    beacons = simulate_beacons(tracks, fp, rssmap, rng, tx_power_dbm=cfg.tx_power_dbm, sigma_db=cfg.sigma_db, period_s=cfg.period_s)
    truth = TruthLog(np.concatenate(truth_t), np.array(truth_m, dtype=object), np.concatenate(truth_xy))
    atomic_write_text(folder / "beacons.csv", beacons_csv_text(beacons))
    atomic_write_text(folder / "truth.csv", truth_csv_text(truth))
    top = {
        "name": "demo",
        "description": f"synthetic team of {cfg.n_members} on {cfg.floorplan} (seed {cfg.seed}), made by clips_fusion.demo_scenario",
        "floorplan": "floorplan.txt",
        "cell_m": float(cfg.cell_m),
        "tx_power_dbm": float(cfg.tx_power_dbm),
        "alpha_db": float(cfg.alpha_db),
        "round_s": float(cfg.round_s),
        "beacons": "beacons.csv",
        "truth": "truth.csv",
    }
    comment = (
        "The bundled demo scenario of `clips demo` (generated by recordings/make_demo.py; do not edit by hand).\n"
        f"Beacons: rssi = tx_power_dbm - L - N(0, {cfg.sigma_db:g} dB), lost below {SENSITIVITY_DBM:g} dBm."
    )
    atomic_write_text(folder / "scenario.toml", scenario_toml_text(top, members, comment))
    return folder


def _thin(t_s: np.ndarray, dt_s: float) -> np.ndarray:
    """Indices of samples at least ``dt_s`` apart (first and last kept)."""
    keep, last = [], -np.inf
    for k, t in enumerate(t_s):
        if t - last >= dt_s:
            keep.append(k)
            last = t
    if keep[-1] != len(t_s) - 1:
        keep.append(len(t_s) - 1)
    return np.asarray(keep, dtype=np.int64)


def _synthesize(synthesize_walk, route, speed, placement, seed, t0, fs_hz=50.0):
    """Call the gait synthesizer (placement names it does not know fall back to its default)."""
    try:
        return synthesize_walk(route, speed, placement=placement, seed=seed, t0_s=t0, fs_hz=fs_hz)
    except ValueError as e:
        if "placement" not in str(e):
            raise
        return synthesize_walk(route, speed, seed=seed, t0_s=t0, fs_hz=fs_hz)
