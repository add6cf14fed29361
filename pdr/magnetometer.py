"""Hard-iron calibration of a phone's magnetometer from the walk itself.

A phone's own magnetised parts add a constant device-frame field ``b`` to every reading:
``m_k = R_kᵀ B + b`` (``R_k`` the phone's attitude, ``B`` the earth's field).  Android calibrates
``b`` away when the user has waved the phone in a figure of eight; many phones in the field have
not been (a Samsung in ../shared/data/sensorlogger-eth reads 13-32 µT as it turns, where the earth
gives one value, and its compass is off by a sinusoid of ±30° of the walking direction; see
``benchmarks/bench_pdr_gps.py``).  A walk with turns shows ``b``: after removing it, the field
has one norm ``|m_k − b| = |B|`` and one vertical component ``(m_k − b)·up_k = B_up`` at every
heading.  :func:`fit_hard_iron` finds ``b`` as the robust least-squares solution of these two
equations (soft-L1 loss: a steel door is an outlier, not a datum), with a weak prior
``b ~ N(0, σ_b² I)`` (:data:`PRIOR_SIGMA_UT`), bounded to the earth's field
(:data:`EARTH_FIELD_UT`), started from no offset, from the algebraic sphere through the readings
(``|m|² = 2 m·b + c``, linear) and from that sphere's centre across the mean up with the along-up
part an earth's vertical field of either sign leaves (an offset of 100-300 µT is a far-off minimum
from 0).  A phone that hardly tilts does not show ``b`` along its up (it trades off against ``|B|``,
and a fit runs to a bound); then ``b`` is fitted across the walk's mean up only, which is what
moves a level phone's heading.

Indoors the field's norm also varies from place to place (steel, wiring), and an offset can be
fitted to that too: on the ILC walks (phones Android had calibrated) five of 26 fits passed the
norm tests and three of them moved the compass 6-20° further from the phone's own rotation vector.
An offset is a function of the phone's heading, a building's field of its position; the gyroscope
tells them apart.  :func:`gyro_agreement_deg` compares the compass' turns with the gyroscope's over
:data:`GYRO_LAG_S`, and :func:`pdr.heading.estimate_heading` keeps the fit only when it brings them
closer by :data:`MAX_GYRO_RATIO` (without a gyroscope, only a spread that drops to
:data:`MAX_SPREAD_RATIO_NO_GYRO` of what it was).

The fit is used only when the walk shows it (:class:`HardIron` ``accepted``): the phone must have
turned through :data:`MIN_COVERAGE_DEG` of the circle (by the gyroscope's yaw; without one, by the
corrected field's direction, which a spurious offset on a straight walk can make seem to turn),
the norm's spread must drop to at most :data:`MAX_SPREAD_RATIO` of what it was, the
offset must matter (:data:`MIN_OFFSET_UT`), and the horizontal field that is left must be an
earth's (:data:`HORIZONTAL_FIELD_UT`).  Otherwise the readings are left as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PRIOR_SIGMA_UT = 50.0  # σ_b of the offset's prior (phones: up to a few tens of µT)
NOISE_UT = 2.0  # the soft-L1 scale: field noise and small disturbances, µT
MIN_COVERAGE_DEG = 200.0  # the horizontal field must turn through this much of the circle in the phone
MAX_SPREAD_RATIO = 0.6  # the norm's spread (MAD) after / before must be at most this
MIN_OFFSET_UT = 2.0  # a smaller offset moves the heading by less than ~5° on a 25 µT field: left alone
HORIZONTAL_FIELD_UT = (5.0, 60.0)  # the earth's horizontal field, µT (~0 at the magnetic poles, 40 at the equator)
MIN_SAMPLES = 50
EARTH_FIELD_UT = (20.0, 75.0)  # |B| of the earth's field anywhere (22-67 µT), with room for a building's
MAX_OFFSET_UT = 400.0  # the largest hard-iron offset searched, per axis
START_VERTICAL_UT = 40.0  # the earth's vertical field a start assumes (|B| sin(dip) at mid-latitudes)
BOUND_MARGIN = 0.005  # a fitted value this near a bound (share of its range) is the fit running away
GYRO_LAG_S = 10.0  # gyro_agreement_deg: the compass' and the gyroscope's turns compared over this lag
MIN_TURN_DEG = 30.0  # gyro_agreement_deg: the pairs across a turn of at least this
MIN_TURN_PAIRS = 20
MAX_GYRO_RATIO = 0.8  # the fit is kept when it brings the compass' turns this much closer to the gyroscope's
MAX_SPREAD_RATIO_NO_GYRO = 0.3  # without a gyroscope to check against, the norm's spread must drop this much


@dataclass(frozen=True)
class HardIron:
    """The result of :func:`fit_hard_iron`.

    ``offset_ut`` is ``b`` (device frame, µT; zeros when not accepted), ``field_ut`` ``|B|``,
    ``vertical_ut`` ``B_up``; ``spread_before_ut`` / ``spread_after_ut`` the median absolute
    deviation of ``|m_k|`` and ``|m_k − b|``; ``coverage_deg`` how much of the circle the
    horizontal field's direction in the phone covered; ``reason`` why it was not accepted ("" when
    it was).
    """

    offset_ut: tuple[float, float, float]
    field_ut: float
    vertical_ut: float
    spread_before_ut: float
    spread_after_ut: float
    coverage_deg: float
    accepted: bool
    reason: str = ""

    @property
    def horizontal_ut(self) -> float:
        return math.sqrt(max(self.field_ut ** 2 - self.vertical_ut ** 2, 0.0))


def _mad(x: np.ndarray) -> float:
    return float(np.median(np.abs(x - np.median(x))))


def _basis_across(up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit mean ``u`` of ``up`` and two unit vectors ``e1``, ``e2`` across it: (u, e1, e2)."""
    u = np.asarray(up, float).mean(axis=0)
    u /= max(np.linalg.norm(u), 1e-12)
    e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return u, e1, np.cross(u, e1)


def _circle_covered_deg(angle_rad: np.ndarray, bins: int) -> float:
    """360° minus the largest empty arc of the angles (in ``bins`` bins, circular)."""
    ang = np.mod(np.asarray(angle_rad, float), 2 * math.pi)
    ang = ang[np.isfinite(ang)]
    if ang.size == 0:
        return 0.0
    occupied = np.zeros(bins, bool)
    occupied[(ang / (2 * math.pi) * bins).astype(int) % bins] = True
    run = best = 0
    for v in np.concatenate([~occupied, ~occupied]):  # circular: the longest run of empty bins
        run = run + 1 if v else 0
        best = max(best, run)
    return 360.0 * (1.0 - min(best, bins) / bins)


def coverage_deg(up: np.ndarray, mag_ut: np.ndarray, bins: int = 36) -> float:
    """How much of the circle (degrees) the horizontal field's direction covers in the device frame:
    360° minus the largest empty arc of its angles about the mean ``up``, in ``bins`` bins."""
    m = np.asarray(mag_ut, float)
    _, e1, e2 = _basis_across(up)
    return _circle_covered_deg(np.arctan2(m @ e2, m @ e1), bins)


def yaw_coverage_deg(yaw_rad: np.ndarray, bins: int = 36) -> float:
    """How much of the circle (degrees) the phone's yaw covered: 360° minus the largest empty arc of
    its angles (mod 2π) in ``bins`` bins."""
    return _circle_covered_deg(yaw_rad, bins)


def fit_hard_iron(up: np.ndarray, mag_ut: np.ndarray, yaw_rad: np.ndarray | None = None) -> HardIron:
    """The magnetometer's hard-iron offset ``b`` from a walk (module notes).

    Parameters
    ----------
    up : (n, 3) array_like
        Unit "up" (against gravity) in the device frame at each reading.
    mag_ut : (n, 3) array_like
        The magnetometer readings ``m_k``, µT, device frame.
    yaw_rad : (n,) array_like, optional
        The phone's yaw at each reading (the gyroscope's integrated yaw, any origin): how far the
        walk turned the phone is measured on it (:func:`yaw_coverage_deg`).  Without it, on the
        directions of the corrected field (:func:`coverage_deg`), which an offset fitted to a
        straight walk can make seem to turn.

    Returns
    -------
    HardIron
        ``accepted`` False (and a zero offset) when the walk does not show the offset; its
        ``reason`` says why.

    Raises
    ------
    ValueError
        For arrays of other shapes than (n, 3), or non-finite values.
    """
    from scipy.optimize import least_squares

    up = np.asarray(up, float)
    m = np.asarray(mag_ut, float)
    if up.ndim != 2 or up.shape[1] != 3 or m.shape != up.shape:
        raise ValueError(f"up and mag_ut must be (n, 3) arrays of the same shape, got {up.shape} and {m.shape}")
    if not (np.isfinite(up).all() and np.isfinite(m).all()):
        raise ValueError("up and mag_ut must be finite")
    norm = np.linalg.norm(m, axis=1)
    before = _mad(norm) if len(m) else 0.0

    def result(b, field, vert, after, cover, reason):
        ok = not reason
        return HardIron(tuple(float(v) for v in (b if ok else np.zeros(3))), float(field), float(vert), before,
                        float(after), float(cover), ok, reason)

    if yaw_rad is not None and np.shape(yaw_rad) != (len(m),):
        raise ValueError(f"yaw_rad must have one angle per reading ({len(m)}), got shape {np.shape(yaw_rad)}")
    if len(m) < MIN_SAMPLES:
        return result(np.zeros(3), np.median(norm) if len(m) else 0.0, 0.0, before, 0.0,
                      f"{len(m)} readings (at least {MIN_SAMPLES})")
    vert0 = np.einsum("ij,ij->i", m, up)

    def solve(axes):
        """b within span(axes), |B| and B_up by bounded robust least squares: the earth's field and an
        offset a phone can carry (a field far larger than the earth's makes every norm alike
        whatever b is: the fit's degenerate way out)."""
        k = len(axes)

        def residuals(p):
            d = m - p[:k] @ axes
            return np.concatenate([np.linalg.norm(d, axis=1) - p[k], np.einsum("ij,ij->i", d, up) - p[k + 1],
                                   p[:k] * (NOISE_UT / PRIOR_SIGMA_UT)])

        lo = np.concatenate([np.full(k, -MAX_OFFSET_UT), [EARTH_FIELD_UT[0], -EARTH_FIELD_UT[1]]])
        hi = np.concatenate([np.full(k, MAX_OFFSET_UT), [EARTH_FIELD_UT[1], EARTH_FIELD_UT[1]]])
        best = None
        for b0 in starts:  # from no offset and from the algebraic sphere's centre: a large offset
            c = np.clip(axes @ b0, lo[:k] + 1e-6, hi[:k] - 1e-6)  # is a far-off minimum from 0
            d0 = m - c @ axes  # |B| and B_up as that start leaves them
            p0 = np.clip(np.concatenate([c, [float(np.median(np.linalg.norm(d0, axis=1))),
                                            float(np.median(np.einsum("ij,ij->i", d0, up)))]]), lo + 1e-6, hi - 1e-6)
            sol = least_squares(residuals, p0, loss="soft_l1", f_scale=NOISE_UT, bounds=(lo, hi))
            if best is None or sol.cost < best.cost:
                best = sol
        x = best.x
        at_bound = bool(np.any(np.minimum(x - lo, hi - x) < BOUND_MARGIN * (hi - lo)))
        return x[:k] @ axes, float(x[k]), float(x[k + 1]), at_bound

    # starts: no offset; the sphere through the readings (|m|² = 2 m·b + c, linear: Kasa); and, as a
    # level walk leaves the sphere's centre along the up undetermined, that centre across the mean up
    # with the along-up part that leaves an earth's vertical field of either sign (either hemisphere)
    sphere = np.linalg.lstsq(np.column_stack([2 * m, np.ones(len(m))]), norm ** 2, rcond=None)[0][:3]
    starts = [np.zeros(3)]
    if np.all(np.isfinite(sphere)):
        u, _, _ = _basis_across(up)
        across = sphere - (sphere @ u) * u
        starts += [sphere] + [across + (float(np.mean(vert0)) - v) * u for v in (-START_VERTICAL_UT, START_VERTICAL_UT)]

    b, field, vert, at_bound = solve(np.eye(3))
    if at_bound:  # the walk does not show b along its up (the phone hardly tilted): b across it only
        _, e1, e2 = _basis_across(up)
        b, field, vert, at_bound = solve(np.stack([e1, e2]))
    d = m - b
    after = _mad(np.linalg.norm(d, axis=1))
    cover = yaw_coverage_deg(yaw_rad) if yaw_rad is not None else coverage_deg(up, d)
    horiz = math.sqrt(max(field ** 2 - vert ** 2, 0.0))
    size = float(np.linalg.norm(b))
    if cover < MIN_COVERAGE_DEG:
        reason = f"the walk turned the phone through {cover:.0f}° of the circle (at least {MIN_COVERAGE_DEG:g}°)"
    elif at_bound:
        reason = "the fit ran to the edge of the earth's field: the walk does not show the offset"
    elif size < MIN_OFFSET_UT:
        reason = f"the offset, {size:.1f} µT, is below {MIN_OFFSET_UT:g} µT"
    elif not after <= MAX_SPREAD_RATIO * before:
        reason = f"the field's spread went from {before:.1f} to {after:.1f} µT only"
    elif not HORIZONTAL_FIELD_UT[0] <= horiz <= HORIZONTAL_FIELD_UT[1]:
        reason = f"the horizontal field left, {horiz:.1f} µT, is not the earth's"
    else:
        reason = ""
    return result(b, field, vert, after, cover, reason)


def gyro_agreement_deg(z_rad: np.ndarray, gyro_cum_rad: np.ndarray, lag: int,
                       min_turn_deg: float = MIN_TURN_DEG) -> float:
    """Median |(z_{k+L} − z_k) − (ψ_{k+L} − ψ_k)| in degrees over the pairs in which the gyroscope
    turned by at least ``min_turn_deg`` (all pairs when fewer than :data:`MIN_TURN_PAIRS` did): how
    far the compass' turns over ``lag`` samples are from the gyroscope's (``ψ`` its integrated
    yaw; the gyroscope's bias over ``L`` is small, and a hard-iron offset's error changes across a
    turn, by up to twice its amplitude, where on a straight stretch it cancels).  NaN when the
    series are shorter than ``lag + 1``."""
    z = np.asarray(z_rad, float)
    g = np.asarray(gyro_cum_rad, float)
    if z.shape != g.shape or z.ndim != 1:
        raise ValueError(f"z_rad and gyro_cum_rad must be 1-D arrays of one length, got {z.shape} and {g.shape}")
    if not 0 < lag < len(z):
        return float("nan")
    turn = g[lag:] - g[:-lag]
    d = np.angle(np.exp(1j * ((z[lag:] - z[:-lag]) - turn)))
    ok = np.isfinite(d)
    turned = ok & (np.abs(turn) >= math.radians(min_turn_deg))
    if turned.sum() >= MIN_TURN_PAIRS:
        ok = turned
    return float(np.degrees(np.median(np.abs(d[ok])))) if ok.any() else float("nan")
