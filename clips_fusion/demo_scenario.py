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

Phone trouble (off by default; the benchmarks turn it on, see :class:`DemoConfig`):

* a constant heading offset ``θ_k`` per member (a magnetometer / rotation vector reading rotated,
  as a phone does indoors): member k's phone walks its route rotated clockwise by ``θ_k`` about the
  start ``P_0``, ``P' = P_0 + R(θ_k)(P − P_0)`` with ``R(θ) = [[cos θ, sin θ], [−sin θ, cos θ]]``
  (x east, y north, headings clockwise from north), so every absolute heading the phone gives
  reads ``h + θ_k`` while the gyroscope sees the same turns; the truth stays the unrotated route;
* a stride error ``e_k`` per member: the scenario gives member k a stride profile
  (``profiles/<name>.json``) of the synthesizer's own gait (``f = 1.8 (v/1.3)^0.5`` Hz,
  ``s = v / f``) with every stride scaled by ``1 + e_k`` (the profile of a different walker);
* known entry points: ``start_xy_m`` of the chosen members is their true start.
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
DEMO_NAMES = ("ana", "ben", "chloe", "dev", "eli", "fay", "gus", "hana",
              "ivo", "jun", "kai", "lea", "max", "nia", "oto", "pia")  # teams of up to 16 (the paper simulates 1-15)
SENSITIVITY_DBM = -95.0


@dataclass(frozen=True)
class DemoConfig:
    """Knobs of the demo scenario (units in the names).

    ``floorplan`` is a file name in recordings/floorplans/ or the path of any text grid.  The last
    three fields add phone trouble and are off by default (the bundled demo is made without them):

    * ``heading_offsets_deg``: member k's phone reads every absolute heading rotated clockwise by
      ``heading_offsets_deg[k % len]`` degrees (None: no offset; see the module docstring);
    * ``stride_errors_frac``: member k gets a stride profile with strides ``1 + e`` times the true
      ones, ``e = stride_errors_frac[k % len]`` (None: no profile, the static stride);
    * ``entry_members``: indices of the members whose true start is written as ``start_xy_m`` (a
      known entry point).

    ``entry_together_m`` (None: every member starts on its own random cell) makes a team that enters
    together, as first responders do by one door: one entry cell is drawn, and every member's route
    starts on a cell (distinct while there are enough) whose walk from the entry cell along the
    accessible cells (4-connected, cell centre to cell centre) is at most this many metres; 0 puts
    the whole team on the entry cell.  The routes then part, each its own random room search.
    """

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
    heading_offsets_deg: tuple[float, ...] | None = None  # member k's compass offset (clockwise +), degrees
    stride_errors_frac: tuple[float, ...] | None = None  # member k's profile stride error (0.05 = 5 % long)
    entry_members: tuple[int, ...] = ()  # members whose start point is known (scenario start_xy_m)
    radio_offsets_db: tuple[tuple[float, float], ...] | None = None  # member k's phone (tx, rx) offsets, dB
    radio_offsets_in_toml: bool = False  # scenario.toml states them (tx_offset_db, rx_offset_db, sensitivity_dbm): a calibrated team
    sensitivities_dbm: tuple[float, ...] | None = None  # member k's receiver sensitivity, dBm (None: SENSITIVITY_DBM)
    entry_together_m: float | None = None  # a team that enters together: every route starts within this walk of one entry cell

    def __post_init__(self):
        if not 2 <= int(self.n_members) <= len(DEMO_NAMES):
            raise ValueError(f"n_members = {self.n_members!r} must be in [2, {len(DEMO_NAMES)}]")
        if not self.walk_m >= 10:
            raise ValueError(f"walk_m = {self.walk_m!r} must be >= 10 m")
        if self.entry_together_m is not None and not (isinstance(self.entry_together_m, (int, float))
                                                      and not isinstance(self.entry_together_m, bool)
                                                      and math.isfinite(self.entry_together_m)
                                                      and 0 <= self.entry_together_m <= 1000):
            raise ValueError(f"entry_together_m = {self.entry_together_m!r} must be None or a walk in [0, 1000] m")
        if self.heading_offsets_deg is not None:
            h = tuple(self.heading_offsets_deg)
            if not h or not all(math.isfinite(float(v)) and -180 <= float(v) <= 180 for v in h):
                raise ValueError(f"heading_offsets_deg = {self.heading_offsets_deg!r} must be one or more angles in [-180, 180] degrees")
        if self.stride_errors_frac is not None:
            e = tuple(self.stride_errors_frac)
            if not e or not all(math.isfinite(float(v)) and -0.5 <= float(v) <= 0.5 for v in e):
                raise ValueError(f"stride_errors_frac = {self.stride_errors_frac!r} must be one or more fractions in [-0.5, 0.5]")
        if self.radio_offsets_db is not None:
            r = tuple(self.radio_offsets_db)
            if not r or not all(len(v) == 2 and all(math.isfinite(float(x)) and abs(float(x)) <= 30 for x in v) for v in r):
                raise ValueError(f"radio_offsets_db = {self.radio_offsets_db!r} must be one or more (tx_db, rx_db) pairs "
                                 "within ±30 dB")
        if self.sensitivities_dbm is not None:
            s = tuple(self.sensitivities_dbm)
            if not s or not all(math.isfinite(float(v)) and -150 <= float(v) <= 0 for v in s):
                raise ValueError(f"sensitivities_dbm = {self.sensitivities_dbm!r} must be one or more levels in [-150, 0] dBm")
        for k in self.entry_members:
            if isinstance(k, bool) or not float(k).is_integer() or not 0 <= int(k) < int(self.n_members):
                raise ValueError(f"entry_members = {self.entry_members!r}: each must be a member index in [0, {int(self.n_members) - 1}]")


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


def team_routes(floorplan, n_members: int, walk_m: float, rng: np.random.Generator,
                entry_together_m: float | None = None) -> list[np.ndarray]:
    """Room-to-room routes (corner waypoints, metres) of ``walk_m`` each from distinct random cells, or
    (``entry_together_m``) from cells within that walk of one random entry cell (:func:`together_starts`)."""
    from .mobility import PathPlanner, find_rooms, rrsm_walk

    rooms = find_rooms(floorplan)
    planner = PathPlanner(floorplan)
    n_ticks = int(math.ceil(walk_m / floorplan.cell_m))
    if entry_together_m is None:
        starts = rng.choice(floorplan.n_accessible, size=n_members, replace=False)
    else:
        starts = together_starts(floorplan, n_members, entry_together_m, rng, planner=planner)
    routes = []
    for s in starts:
        cells = rrsm_walk(floorplan, rooms, n_ticks, rng, start=int(s), planner=planner)
        routes.append(corner_points(floorplan.cell_xy_m[cells]))
    return routes


def together_starts(floorplan, n_members: int, radius_m: float, rng: np.random.Generator, planner=None) -> np.ndarray:
    """Start cells of a team that enters together: one entry cell drawn among the accessible cells
    (of the largest connected part), then ``n_members`` cells whose walk from it (4-connected hops of a
    cell) is at most ``radius_m``, distinct while there are that many (the entry cell is one of them)."""
    from .mobility import PathPlanner

    planner = planner or PathPlanner(floorplan)
    n = floorplan.n_accessible
    # the entry cell: drawn where the largest part of the plan is (a walk from it reaches most cells)
    for _ in range(20):
        entry = int(rng.integers(n))
        hops = np.asarray(planner.distances_to(entry), dtype=float)
        if np.isfinite(hops).sum() >= n // 2:
            break
    near = np.flatnonzero(hops * floorplan.cell_m <= float(radius_m) + 1e-9)
    near = near[near != entry]
    k = n_members - 1
    others = rng.choice(near, size=k, replace=near.size < k) if near.size else np.full(k, entry)
    return np.concatenate([[entry], others]).astype(np.int64)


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
    sensitivity_dbm: float | Mapping[str, float] = SENSITIVITY_DBM,
    tx_offset_db: Mapping[str, float] | None = None,
    rx_offset_db: Mapping[str, float] | None = None,
) -> BeaconLog:
    """Peer-to-peer beacons from true tracks: ``rssi = tx_power_dbm + T_i + G_j − L(u_i, u_j) − N(0, σ²)``
    (sender i, receiver j; ``T``, ``G`` the phones' radio offsets, :mod:`clips_fusion.radio`, 0 by default).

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
        sensitivity (dBm: one for every receiver, or a mapping name -> dBm, receivers not in it at
        SENSITIVITY_DBM).
    tx_offset_db, rx_offset_db : mapping name -> dB, optional
        A phone transmitting ``T`` dB above ``tx_power_dbm``, one reporting RSSI ``G`` dB high (phone
        models differ); a beacon is heard while its reported RSSI reaches the sensitivity.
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
            offset = float((tx_offset_db or {}).get(i, 0.0)) + float((rx_offset_db or {}).get(j, 0.0))
            rssi = tx_power_dbm + offset - pl - rng.normal(0.0, sigma_db, pl.size)
            ok = rssi >= (float(sensitivity_dbm.get(j, SENSITIVITY_DBM)) if isinstance(sensitivity_dbm, Mapping)
                          else sensitivity_dbm)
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
    routes = team_routes(fp, cfg.n_members, cfg.walk_m, rng, entry_together_m=cfg.entry_together_m)
    names = DEMO_NAMES[: cfg.n_members]
    members, tracks = [], {}
    radio: dict[str, tuple[float, float]] = {}  # member -> (tx, rx) offsets of its phone, dB
    sensitivity: dict[str, float] = {}  # member -> its receiver's sensitivity, dBm
    truth_t, truth_m, truth_xy = [], [], []
    for k, (name, route) in enumerate(zip(names, routes)):
        say(f"gait of {name}")
        speed = float(rng.uniform(*cfg.speed_mps))
        t0_rec = 1.765e9 + 3600.0 * k + float(rng.uniform(0, 60))  # each phone has its own unix clock
        start = float(rng.uniform(0, cfg.start_spread_s))
        theta = 0.0 if cfg.heading_offsets_deg is None else float(cfg.heading_offsets_deg[k % len(cfg.heading_offsets_deg)])
        phone_route = rotate_about_start(route, theta) if theta else route
        walk = _synthesize(synthesize_walk, phone_route, speed, cfg.placements[k % len(cfg.placements)], cfg.seed * 100 + k, t0_rec, cfg.fs_hz)
        if theta:
            walk = _unrotate_truth(walk, route[0], theta)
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
        member = {"name": name, "recording": rel, "offset_s": round(offset, 6)}
        if cfg.stride_errors_frac is not None:
            err = float(cfg.stride_errors_frac[k % len(cfg.stride_errors_frac)])
            member["profile"] = f"profiles/{name}.json"
            atomic_write_text(folder / member["profile"], _profile_json(gait_profile(err, name=name)))
        if k in cfg.entry_members:
            member["start_xy_m"] = [round(float(xy[0, 0]), 3), round(float(xy[0, 1]), 3)]
        if cfg.radio_offsets_db is not None:
            tx, rx = (float(v) for v in cfg.radio_offsets_db[k % len(cfg.radio_offsets_db)])
            radio[name] = (tx, rx)
            if cfg.radio_offsets_in_toml:
                member["tx_offset_db"], member["rx_offset_db"] = round(tx, 3), round(rx, 3)
        if cfg.sensitivities_dbm is not None:
            sensitivity[name] = float(cfg.sensitivities_dbm[k % len(cfg.sensitivities_dbm)])
            if cfg.radio_offsets_in_toml:
                member["sensitivity_dbm"] = round(sensitivity[name], 3)
        members.append(member)
    say("beacons")
    rssmap = cached_rssmap(fp)
    beacons = simulate_beacons(tracks, fp, rssmap, rng, tx_power_dbm=cfg.tx_power_dbm, sigma_db=cfg.sigma_db, period_s=cfg.period_s,
                               tx_offset_db={n: v[0] for n, v in radio.items()} or None,
                               rx_offset_db={n: v[1] for n, v in radio.items()} or None,
                               sensitivity_dbm=sensitivity or SENSITIVITY_DBM)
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


def rotate_about_start(xy_m: np.ndarray, heading_offset_deg: float) -> np.ndarray:
    """The polyline rotated clockwise by ``heading_offset_deg`` about its first point.

    ``P' = P_0 + R(θ)(P − P_0)``, ``R(θ) = [[cos θ, sin θ], [−sin θ, cos θ]]`` (x east, y north):
    a leg of heading ``h`` (clockwise from north) becomes a leg of heading ``h + θ``.
    """
    xy = np.asarray(xy_m, dtype=float)
    th = math.radians(float(heading_offset_deg))
    c, s = math.cos(th), math.sin(th)
    d = xy - xy[0]
    return xy[0] + np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def _unrotate_truth(walk, origin_xy_m, heading_offset_deg: float):
    """The synthetic walk of a rotated route with its truth (positions, headings, waypoints) turned back."""
    from dataclasses import replace

    th = math.radians(float(heading_offset_deg))
    c, s = math.cos(th), math.sin(th)

    def back(xy):
        d = np.asarray(xy, dtype=float) - np.asarray(origin_xy_m, dtype=float)
        return np.asarray(origin_xy_m, dtype=float) + np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])

    tr = walk.recording.truth
    rec = walk.recording
    if tr.waypoints_xy_m is not None:
        rec = replace(rec, truth=replace(tr, waypoints_xy_m=back(tr.waypoints_xy_m)))
    hd = (np.asarray(walk.heading_deg, dtype=float) - float(heading_offset_deg) + 180.0) % 360.0 - 180.0
    return replace(walk, recording=rec, truth_xy_m=back(walk.truth_xy_m), heading_deg=hd)


def gait_profile(stride_error_frac: float = 0.0, name: str = "walker", speeds_mps=(0.8, 1.1, 1.4, 1.7), lap_m: float = 50.0):
    """A stride profile of :func:`pdr.synth.synthesize_walk`'s default gait, strides scaled by ``1 + e``.

    The synthesizer's walker steps at ``f = 1.8 (v / 1.3)^0.5`` Hz with stride ``s = v / f``; each
    row is a lap of about ``lap_m`` at speed ``v``: ``n = round(lap_m / s)`` steps in ``n / f``
    seconds over ``n · s · (1 + e)`` metres (so the profile's stride is ``(1 + e) s``).
    """
    from pdr.stride import fit_profile
    from pdr.synth import default_cadence_hz

    e = float(stride_error_frac)
    if not (math.isfinite(e) and -0.5 <= e <= 0.5):
        raise ValueError(f"stride_error_frac = {stride_error_frac!r} must be in [-0.5, 0.5]")
    laps = []
    for v in speeds_mps:
        f = float(default_cadence_hz(float(v)))
        s = float(v) / f
        n = int(round(lap_m / s))
        laps.append((round(n * s * (1.0 + e), 4), n, round(n / f, 4)))
    return fit_profile(laps, name=name)


def _profile_json(profile) -> str:
    import json

    return json.dumps(profile.to_json(), indent=2, ensure_ascii=False) + "\n"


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
