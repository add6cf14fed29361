"""Step-and-heading dead-reckoning tracker with covariance (Section IV-C), on filterpy.

State and model (filterpy's symbols)::

    x = [x_m, y_m]        position, metres, x east, y north, starting at (0, 0)
    u_k = s_k [sin h_k, cos h_k]      step k of stride s_k at heading h_k (clockwise from north)
    x' = F x + B u,  F = B = I
    Q_k = J diag(σ_s², σ_h²) Jᵀ,  J = ∂u/∂(s, h) = [[sin h, s cos h], [cos h, −s sin h]]
    P' = F P Fᵀ + Q_k

σ_s is the stride σ (``stride_sigma_frac`` of the stride, default 5 %), σ_h the heading σ at the
step (the heading estimate's own σ, floored at ``heading_sigma_floor_deg``).  Steps are treated as
independent, so the covariance is a lower bound when the heading error is a slow bias.

Displacement events: "every time a distance equal to the distance between two coordinates on the
grid (2 m) is traveled by the user, the path tracking module records the user's direction of
movement".  The walked path length is cut at multiples of ``cell_m`` (the crossing step is split
linearly, in length and in time over the step's last ``τ = min(Δt, 1 s)``: a row more than a second
after the previous one is a stop and then one step, as :class:`~pdr.displacement.WalkedPath` has
it, so the event's time is when the walker crossed the mark), and each
:class:`~pdr.displacement.Displacement` carries the vector since the previous event and the
covariance of that segment alone (Σ of its steps' ``Q``, the split step's share scaled by its
fraction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .displacement import MAX_STEP_S, Displacement


@dataclass(frozen=True)
class Track:
    """A dead-reckoned trajectory: one row at the start, then one per step.

    Attributes
    ----------
    t_s : ndarray (n+1,)
    x_m, y_m : ndarray (n+1,)
        Position, x east, y north, from (0, 0).
    heading_deg : ndarray (n+1,)
        Heading of the step that ended at the row (row 0: the initial heading), clockwise from north.
    cov_m2 : ndarray (n+1, 2, 2)
        Covariance of (x, y).
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    cov_m2: np.ndarray

    def __len__(self) -> int:
        return int(len(self.t_s))

    @property
    def xy_m(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m])


def _validate(t, s, h, sh, stride_sigma_frac, cell_m):
    if not (t.shape == s.shape == h.shape == sh.shape):
        raise ValueError(f"step_t_s, stride_m, heading_rad and heading_sigma_rad must have equal lengths, "
                         f"got {t.size}, {s.size}, {h.size}, {sh.size}")
    if np.any(np.diff(t) < 0):
        raise ValueError("step_t_s must be non-decreasing")
    if np.any(~np.isfinite(s)) or np.any(s < 0) or np.any(s > 5):
        raise ValueError("stride_m must be finite and within [0, 5] m")
    if not (math.isfinite(stride_sigma_frac) and 0 <= stride_sigma_frac <= 1):
        raise ValueError(f"stride_sigma_frac must be in [0, 1], got {stride_sigma_frac!r}")
    if cell_m is not None and not (math.isfinite(cell_m) and 0.1 <= cell_m <= 100):
        raise ValueError(f"cell_m must be in [0.1, 100] m, got {cell_m!r}")


def _step_q(s, h, sh, stride_sigma_frac):
    """Per-step process noise Q_k (n, 2, 2) = J diag(σ_s², σ_h²) Jᵀ."""
    sin, cos = np.sin(h), np.cos(h)
    vs = (stride_sigma_frac * s) ** 2
    vh = sh ** 2
    jsx, jhx = sin, s * cos  # ∂x/∂s, ∂x/∂h
    jsy, jhy = cos, -s * sin
    q = np.empty((len(s), 2, 2))
    q[:, 0, 0] = jsx * jsx * vs + jhx * jhx * vh
    q[:, 1, 1] = jsy * jsy * vs + jhy * jhy * vh
    q[:, 0, 1] = q[:, 1, 0] = jsx * jsy * vs + jhx * jhy * vh
    return q


def track_steps(step_t_s, stride_m, heading_rad, heading_sigma_rad=None, *, t0_s: float | None = None,
                h0_rad: float | None = None, stride_sigma_frac: float = 0.05,
                heading_sigma_floor_deg: float = 2.0, cell_m: float | None = 2.0
                ) -> tuple[Track, list[Displacement]]:
    """Dead-reckon steps with a ``filterpy.kalman.KalmanFilter`` (predict-only; no position fixes).

    Parameters
    ----------
    step_t_s : array (n,)
        Step times, seconds.
    stride_m : array (n,)
        Stride of each step, metres.
    heading_rad : array (n,)
        Walking heading at each step, radians clockwise from north.
    heading_sigma_rad : array (n,), optional
        1-σ of each heading; default the floor.
    t0_s, h0_rad : float, optional
        Time and heading of the start row (default: first step's).
    stride_sigma_frac : float
        Stride 1-σ as a fraction of the stride.
    heading_sigma_floor_deg : float
        Lower bound of the per-step heading σ.
    cell_m : float or None
        Length walked between displacement events; ``None`` for no events.

    Returns
    -------
    (Track, list[Displacement])
    """
    from filterpy.kalman import KalmanFilter

    t = np.asarray(step_t_s, float).reshape(-1)
    s = np.asarray(stride_m, float).reshape(-1)
    h = np.asarray(heading_rad, float).reshape(-1)
    sh = np.zeros_like(h) if heading_sigma_rad is None else np.asarray(heading_sigma_rad, float).reshape(-1)
    _validate(t, s, h, sh, stride_sigma_frac, cell_m)
    sh = np.maximum(sh, math.radians(heading_sigma_floor_deg))
    n = len(t)
    q = _step_q(s, h, sh, stride_sigma_frac)
    u = np.column_stack([s * np.sin(h), s * np.cos(h)])

    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=2)
    kf.x = np.zeros((2, 1))
    kf.P = np.zeros((2, 2))
    kf.F = np.eye(2)
    kf.B = np.eye(2)
    xs = np.zeros((n + 1, 2))
    ps = np.zeros((n + 1, 2, 2))
    for k in range(n):
        kf.predict(u=u[k].reshape(2, 1), Q=q[k])  # x = Fx + Bu ; P = FPF' + Q
        xs[k + 1] = kf.x[:, 0]
        ps[k + 1] = kf.P
    if t0_s is None:
        t0_s = float(t[0]) if n else 0.0
    if h0_rad is None:
        h0_rad = float(h[0]) if n else 0.0
    track = Track(
        t_s=np.concatenate([[t0_s], t]),
        x_m=xs[:, 0].copy(),
        y_m=xs[:, 1].copy(),
        heading_deg=np.mod(np.degrees(np.concatenate([[h0_rad], h])), 360.0),
        cov_m2=ps,
    )
    events = [] if cell_m is None else displacement_events(track.t_s, u, q, cell_m)
    return track, events


def displacement_events(t_rows_s: np.ndarray, u_m: np.ndarray, q_m2: np.ndarray, cell_m: float = 2.0
                        ) -> list[Displacement]:
    """Cut the walked path at every ``cell_m`` of path length (see the module notes).

    ``t_rows_s`` has one more entry than ``u_m`` (the start row), ``u_m`` (n, 2) are the step
    vectors, ``q_m2`` (n, 2, 2) their covariances.
    """
    n = len(u_m)
    if n == 0:
        return []
    length = np.hypot(u_m[:, 0], u_m[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(length)])
    n_ev = int(math.floor(cum[-1] / cell_m + 1e-9))
    if n_ev == 0:
        return []
    marks = cell_m * np.arange(1, n_ev + 1)
    # step k (0-based) covers cum[k]..cum[k+1]; mark lies in step k where cum[k] < mark <= cum[k+1]
    ks = np.clip(np.searchsorted(cum, marks, side="left") - 1, 0, n - 1)
    frac = np.where(length[ks] > 0, (marks - cum[ks]) / np.where(length[ks] > 0, length[ks], 1.0), 1.0)
    pos = np.concatenate([[[0.0, 0.0]], np.cumsum(u_m, axis=0)])
    qcum = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(q_m2, axis=0)])
    ev_xy = pos[ks] + frac[:, None] * u_m[ks]
    ev_q = qcum[ks] + frac[:, None, None] * q_m2[ks]
    # the step takes the last τ = min(Δt, MAX_STEP_S) of its row interval (WalkedPath's model)
    tau = np.minimum(t_rows_s[ks + 1] - t_rows_s[ks], MAX_STEP_S)
    ev_t = t_rows_s[ks + 1] - tau + frac * tau
    prev_xy = np.vstack([[0.0, 0.0], ev_xy[:-1]])
    prev_q = np.concatenate([np.zeros((1, 2, 2)), ev_q[:-1]])
    out = []
    for j in range(n_ev):
        dx, dy = ev_xy[j] - prev_xy[j]
        c = ev_q[j] - prev_q[j]
        out.append(Displacement(
            t_s=float(ev_t[j]), dx_m=float(dx), dy_m=float(dy),
            cov_m2=((float(c[0, 0]), float(c[0, 1])), (float(c[1, 0]), float(c[1, 1]))),
            heading_deg=float(np.mod(np.degrees(np.arctan2(dx, dy)), 360.0)),
        ))
    return out


def track_steps_reference(stride_m, heading_rad, heading_sigma_rad=None, *,
                          stride_sigma_frac: float = 0.05, heading_sigma_floor_deg: float = 2.0):
    """Plain numpy reference of the tracker's mean and covariance (cumulative sums); returns
    ``(x_m, y_m, cov_m2)`` with the start row."""
    s = np.asarray(stride_m, float)
    h = np.asarray(heading_rad, float)
    sh = np.zeros_like(h) if heading_sigma_rad is None else np.asarray(heading_sigma_rad, float)
    sh = np.maximum(sh, math.radians(heading_sigma_floor_deg))
    x = np.concatenate([[0.0], np.cumsum(s * np.sin(h))])
    y = np.concatenate([[0.0], np.cumsum(s * np.cos(h))])
    q = _step_q(s, h, sh, stride_sigma_frac)
    p = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(q, axis=0)])
    return x, y, p
