"""The phones' radios: per-phone transmit and receive offsets of the peer-to-peer beacons.

Section IV-B's RSS model reads a beacon's path loss as ``m(i ← j) = P_tx − rssi`` with one
transmit power for the team.  Phones of different models transmit and report RSSI differently, by
several dB each (the exposure-notification calibration tables list per-model corrections of up to
about ±10 dB); the model then reads a loud phone as a near one.  With a transmit offset ``T_j``
(sender ``j`` transmits ``T_j`` dB above ``P_tx``) and a receive offset ``G_i`` (receiver ``i``
reports ``G_i`` dB more than it received),

    rssi(i ← j) = P_tx + T_j + G_i − L(x_i, x_j) − n,        n ~ N(0, σ²),

so ``m(i ← j) = P_tx + T_j + G_i − rssi`` is the path loss again (:func:`pathloss_of_beacons_db`).
Only the sums ``T_j + G_i`` matter: offsets ``(T + c, G − c)`` describe the same radios.

A beacon is heard while ``rssi ≥ S_i`` (receiver ``i``'s sensitivity, on the RSSI it reports), i.e.
while ``m ≤ m_max,i + T_j + G_i`` with ``m_max,i = P_tx − S_i``: each link has its own censoring
threshold (:func:`link_max_pathloss_db`), and :class:`Unheard` carries it into the engines' censored
likelihood.  Receivers differ here too (chipsets, antennas, cases): one that reports nothing below
−88 dBm while the scenario assumes −95 leaves out beacons whose path loss lay 7 dB *below* the
assumed threshold, and each of them would be read as a team mate farther away than it was.
:func:`estimate_sensitivity_dbm` fits every receiver's ``S_i`` from the beacons it heard and missed
between known positions.

:func:`estimate_radio_offsets` fits ``T`` and ``G`` by least squares from beacons whose senders'
and receivers' positions are known (a rehearsal with ground truth, or the team's smoothed tracks):
the residuals ``rssi − (P_tx − L)`` are ``T_j + G_i + n``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

REPORT_LINK_DB = 3.0  # clips locate names the phones' offsets when a link reads this far from the model

REPORT_SENSITIVITY_DB = 2.0  # clips locate names a receiver whose fitted sensitivity is this far from the configured one

__all__ = ["REPORT_LINK_DB", "REPORT_SENSITIVITY_DB", "RadioOffsets", "SensitivityFit", "Unheard", "estimate_radio_offsets",
           "estimate_radio_offsets_reference", "estimate_sensitivity_dbm", "link_max_pathloss_db", "pathloss_of_beacons_db"]


def pathloss_of_beacons_db(rssi_dbm: np.ndarray, sender: Sequence[str], receiver: Sequence[str], tx_power_dbm: float,
                           tx_offset_db: Mapping[str, float] | None = None,
                           rx_offset_db: Mapping[str, float] | None = None) -> np.ndarray:
    """``m(i ← j) = P_tx + T_j + G_i − rssi`` (dB) of every beacon (a member not in the mappings: 0)."""
    pl = float(tx_power_dbm) - np.asarray(rssi_dbm, float)
    for offsets, who in ((tx_offset_db, sender), (rx_offset_db, receiver)):
        if offsets and any(offsets.values()):
            pl = pl + np.array([float(offsets.get(n, 0.0)) for n in who])
    return pl


def link_max_pathloss_db(max_pathloss_db: float | Mapping[str, float], names: Sequence[str],
                         tx_offset_db: Mapping[str, float] | None = None,
                         rx_offset_db: Mapping[str, float] | None = None) -> dict[tuple[str, str], float]:
    """Every link's censoring threshold ``(receiver i, sender j) -> m_max,i + T_j + G_i``.

    Receiver ``i`` hears sender ``j`` while the RSSI it reports reaches its sensitivity ``S_i``, i.e.
    while ``m(i ← j) ≤ m_max,i + T_j + G_i`` with ``m_max,i = P_tx − S_i``: a beacon not heard says the
    path loss was above that (the engines' censored likelihood, with :class:`Unheard`).
    ``max_pathloss_db`` is one ``m_max`` for every receiver or a mapping receiver -> ``m_max,i``."""
    tx = {n: float((tx_offset_db or {}).get(n, 0.0)) for n in names}
    rx = {n: float((rx_offset_db or {}).get(n, 0.0)) for n in names}
    if isinstance(max_pathloss_db, Mapping):
        m_max = {n: float(max_pathloss_db[n]) for n in names}
    else:
        m_max = {n: float(max_pathloss_db) for n in names}
    return {(i, j): m_max[i] + tx[j] + rx[i] for i in names for j in names if i != j}


@dataclass(frozen=True, slots=True)
class Unheard:
    """A beacon its receiver did not hear, on a link censored at ``max_pathloss_db`` (the link's own
    threshold, :func:`link_max_pathloss_db`); the engines read ``None`` as their one ``m_max``."""

    max_pathloss_db: float


@dataclass(frozen=True)
class RadioOffsets:
    """Fitted offsets: ``tx_offset_db[j] + rx_offset_db[i]`` is link ``i ← j``'s (the split between
    the two is the one of least norm); ``n_beacons`` per member (sent + received, used);
    ``rms_residual_db`` after the fit (σ of the shadowing plus the map's error);
    ``beyond_configured_db``: when the offsets include ones the scenario set, the largest link's
    part the fit found on top of them (None: nothing was set); ``sensitivity_dbm``: the receivers
    whose sensitivity :func:`estimate_sensitivity_dbm` could fit, and ``configured_sensitivity_dbm``
    what the scenario assumed for every receiver."""

    tx_offset_db: Mapping[str, float]
    rx_offset_db: Mapping[str, float]
    n_beacons: Mapping[str, int]
    rms_residual_db: float
    beyond_configured_db: float | None = None
    sensitivity_dbm: Mapping[str, "SensitivityFit"] = field(default_factory=dict)
    configured_sensitivity_dbm: Mapping[str, float] = field(default_factory=dict)

    def receivers_apart(self, tolerance_db: float = REPORT_SENSITIVITY_DB) -> dict[str, float]:
        """The receivers whose fitted sensitivity is more than ``tolerance_db`` from the configured
        one: name -> fitted ``S_i`` (dBm)."""
        return {m: f.sensitivity_dbm for m, f in sorted(self.sensitivity_dbm.items())
                if m in self.configured_sensitivity_dbm
                and abs(f.sensitivity_dbm - self.configured_sensitivity_dbm[m]) > tolerance_db}

    def link_db(self, receiver: str, sender: str) -> float:
        return float(self.tx_offset_db[sender] + self.rx_offset_db[receiver])

    def largest_link_db(self) -> float:
        """``max_{i ≠ j} |T_j + G_i|``: how far the loudest or quietest link reads from the model."""
        names = sorted(self.tx_offset_db)
        return max((abs(self.link_db(i, j)) for i in names for j in names if i != j), default=0.0)

    def phone_db(self, member: str) -> float:
        """``T + G`` of one phone (the same for every split ``(T + c, G − c)``): a loud phone (positive)
        makes the links it is on read nearer than they are."""
        return float(self.tx_offset_db[member] + self.rx_offset_db[member])


def _fit(residual_db, sender_idx, receiver_idx, n, ridge):
    """Least squares of ``residual = T[sender] + G[receiver]`` with a tiny ridge (the gauge), from the
    normal equations built by counting (no k x 2n design matrix):
    ``[[diag(N_tx), C], [Cᵀ, diag(N_rx)]] [T; G] = [Σ_tx r; Σ_rx r]``, ``C[j, i]`` the beacons i heard from j."""
    N = np.zeros((2 * n, 2 * n))
    N[np.arange(n), np.arange(n)] = np.bincount(sender_idx, minlength=n)
    N[n + np.arange(n), n + np.arange(n)] = np.bincount(receiver_idx, minlength=n)
    C = np.bincount(sender_idx * n + receiver_idx, minlength=n * n).reshape(n, n).astype(float)
    N[:n, n:], N[n:, :n] = C, C.T
    b = np.concatenate([np.bincount(sender_idx, weights=residual_db, minlength=n),
                        np.bincount(receiver_idx, weights=residual_db, minlength=n)])
    return np.linalg.solve(N + ridge * np.eye(2 * n), b)


def estimate_radio_offsets(rssi_dbm: np.ndarray, sender: Sequence[str], receiver: Sequence[str],
                           pathloss_db: np.ndarray, tx_power_dbm: float, *, max_pathloss_db: float | np.ndarray | None = None,
                           margin_db: float = 15.0, min_beacons: int = 40) -> RadioOffsets | None:
    """Fit every member's ``T`` and ``G`` from beacons between known positions (module notes).

    Parameters
    ----------
    rssi_dbm, sender, receiver : (k,) the beacons
    pathloss_db : (k,) ``L(x_i, x_j)`` at the sender's and receiver's known positions (NaN: unknown,
        the beacon is not used)
    tx_power_dbm : ``P_tx``
    max_pathloss_db, margin_db : only beacons with ``L ≤ m_max − margin`` are used: near the
        sensitivity only the beacons that faded up are heard, and they would bias the fit upwards
        (``m_max`` one value, or one per beacon: its link's threshold, :func:`link_max_pathloss_db`)
    min_beacons : a member is fitted only from at least this many usable beacons (sent and
        received; with fewer its offsets are not estimated, and its beacons leave the fit): one
        beacon of σ = 5 dB fixes a link to 5 dB, forty to about 1 dB

    Returns None when no two members are left.  Solved from the normal equations of the ``2n``
    unknowns (counted, not from a design matrix), with a 1e-6 ridge that picks the least-norm split of
    ``(T + c, G − c)``; :func:`estimate_radio_offsets_reference` is the plain ``lstsq`` fit.
    """
    rssi = np.asarray(rssi_dbm, float)
    L = np.asarray(pathloss_db, float)
    snd, rcv = np.asarray(sender, object), np.asarray(receiver, object)
    if not (rssi.shape == L.shape == snd.shape == rcv.shape):
        raise ValueError(f"rssi_dbm, sender, receiver and pathloss_db must have one shape, got {rssi.shape}, "
                         f"{snd.shape}, {rcv.shape}, {L.shape}")
    use = np.isfinite(rssi) & np.isfinite(L)
    if max_pathloss_db is not None:
        use &= L <= np.asarray(max_pathloss_db, float) - float(margin_db)
    while True:  # members seen too rarely leave the fit, with their beacons
        names, counts = np.unique(np.concatenate([snd[use], rcv[use]]).astype(str), return_counts=True)
        rare = set(names[counts < max(int(min_beacons), 1)].tolist())
        if not rare:
            break
        use &= ~np.isin(snd.astype(str), list(rare)) & ~np.isin(rcv.astype(str), list(rare))
    names = names.tolist()
    if len(names) < 2:
        return None
    index = {m: k for k, m in enumerate(names)}
    si = np.array([index[m] for m in snd[use]])
    ri = np.array([index[m] for m in rcv[use]])
    residual = rssi[use] - (float(tx_power_dbm) - L[use])
    x = _fit(residual, si, ri, len(names), 1e-6)
    n = len(names)
    fitted = x[si] + x[n + ri]
    counts = np.bincount(si, minlength=n) + np.bincount(ri, minlength=n)
    return RadioOffsets({m: float(x[k]) for m, k in index.items()}, {m: float(x[n + k]) for m, k in index.items()},
                        {m: int(counts[k]) for m, k in index.items()}, float(np.sqrt(np.mean((residual - fitted) ** 2))))


def estimate_radio_offsets_reference(residual_db, sender_idx, receiver_idx, n) -> np.ndarray:
    """The plain fit of :func:`estimate_radio_offsets`: the least-norm ``lstsq`` solution
    ``[T_0 … T_{n-1}, G_0 … G_{n-1}]`` of ``residual = T[sender] + G[receiver]`` (tests)."""
    A = np.zeros((len(residual_db), 2 * n))
    for r, (j, i) in enumerate(zip(sender_idx, receiver_idx)):
        A[r, j] += 1.0
        A[r, n + i] += 1.0
    return np.linalg.lstsq(A, np.asarray(residual_db, float), rcond=None)[0]


@dataclass(frozen=True)
class SensitivityFit:
    """One receiver's fitted sensitivity ``S_i`` (dBm, on the RSSI it reports), the lapse ``λ`` (the
    share of beacons it missed whatever their strength: collisions, scans that were busy) and the
    link-rounds near its threshold the fit rests on (within 3 σ of ``S_i``, heard and missed)."""

    sensitivity_dbm: float
    lapse: float
    n_heard: int
    n_missed: int


def _sensitivity_nll(s_dbm: float, lapse: float, expected, heard, sigma_db: float) -> float:
    from scipy.special import log_ndtr

    z = (expected - s_dbm) / sigma_db
    p_heard_log = np.log1p(-lapse) + log_ndtr(z)
    p_missed = lapse + (1.0 - lapse) * np.exp(log_ndtr(-z))
    return float(-(p_heard_log[heard].sum() + np.log(p_missed[~heard]).sum()))


def estimate_sensitivity_dbm(expected_rssi_dbm: np.ndarray, heard: np.ndarray, receiver: Sequence[str], sigma_db: float,
                             *, min_heard: int = 30, min_missed: int = 30,
                             max_lapse: float = 0.5) -> dict[str, SensitivityFit]:
    """Every receiver's sensitivity from the beacons it heard and missed between known positions.

    A beacon is heard while the RSSI its receiver reports, ``r̂ − n`` with ``n ~ N(0, σ²)``, reaches
    the sensitivity ``S_i``; besides, a fraction ``λ`` of beacons is lost whatever their strength.
    So, a probit with a lapse rate,

        P(heard) = (1 − λ) Φ((r̂ − S_i) / σ),

    fitted per receiver by maximum likelihood over ``(S_i, λ)`` (a 0.5 dB grid of ``S_i``, ``λ``
    profiled on it, then a bounded refinement).

    Parameters
    ----------
    expected_rssi_dbm : (k,) ``r̂ = P_tx + T_j + G_i − L(x_i, x_j)``, what receiver ``i`` would report
        of sender ``j``'s beacon in a round, at their known positions (NaN: not used)
    heard : (k,) bool, whether it heard it (a link-round: sender ``j`` sent in the round, as a team
        mate heard it, and receiver ``i`` listened, as it heard someone)
    receiver : (k,) the receiver of each link-round
    sigma_db : σ, the shadowing (the radio fit's RMS residual)
    min_heard, min_missed : a receiver is fitted only when at least this many link-rounds heard and
        missed lie within 3 σ of its fitted ``S_i``; one that was never near its range's end says
        nothing of it

    Returns a mapping receiver -> :class:`SensitivityFit` (receivers not fitted are absent).
    """
    from scipy.optimize import minimize

    r = np.asarray(expected_rssi_dbm, float)
    h = np.asarray(heard, bool)
    rcv = np.asarray(receiver, object)
    if not (r.shape == h.shape == rcv.shape):
        raise ValueError(f"expected_rssi_dbm, heard and receiver must have one shape, got {r.shape}, {h.shape}, {rcv.shape}")
    if not (np.isfinite(sigma_db) and sigma_db > 0):
        raise ValueError(f"sigma_db = {sigma_db!r} must be a positive number of dB")
    if not (0.0 <= max_lapse < 1.0):
        raise ValueError(f"max_lapse = {max_lapse!r} must be in [0, 1)")
    out: dict[str, SensitivityFit] = {}
    ok = np.isfinite(r)
    for name in sorted(set(rcv[ok].astype(str).tolist())):
        sel = ok & (rcv.astype(str) == name)
        e, hh = r[sel], h[sel]
        if hh.sum() < min_heard or (~hh).sum() < min_missed:
            continue
        grid = np.arange(np.floor(e.min()) - 3 * sigma_db, np.ceil(e.max()) + 3 * sigma_db + 0.5, 0.5)
        grid = grid[(grid >= -150.0) & (grid <= 30.0)]
        best = None
        for s0 in grid:
            strong = e > s0 + 3 * sigma_db  # λ profiled: the share missed where the threshold does not bite
            lam = float(np.clip((~hh[strong]).mean() if strong.any() else 0.0, 1e-4, max_lapse))
            nll = _sensitivity_nll(s0, lam, e, hh, sigma_db)
            if best is None or nll < best[0]:
                best = (nll, s0, lam)
        if best is None:
            continue
        _, s0, lam0 = best
        res = minimize(lambda x: _sensitivity_nll(x[0], x[1], e, hh, sigma_db), x0=[s0, lam0], method="L-BFGS-B",
                       bounds=[(s0 - 1.0, s0 + 1.0), (1e-4, max_lapse)])
        s_hat, lam_hat = (float(res.x[0]), float(res.x[1])) if res.success else (float(s0), lam0)
        near = np.abs(e - s_hat) <= 3 * sigma_db
        n_h, n_m = int((hh & near).sum()), int((~hh & near).sum())
        if n_h >= min_heard and n_m >= min_missed:
            out[name] = SensitivityFit(s_hat, lam_hat, n_h, n_m)
    return out
