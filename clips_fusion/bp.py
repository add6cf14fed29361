"""Belief propagation over a team graph of discrete hypotheses (the joint engine's message passing).

Each member ``a`` has hypotheses ``x_a`` with a log unary ``u_a``; each pair of members that heard
each other has one log pair factor ``M_ab(x_a, x_b)`` (the summed beacon log-likelihoods of
:mod:`clips_fusion.joint`).  :func:`team_bp` runs tree-reweighted (fractional) loopy BP on that
graph in the log domain.

A message is a log-sum-exp over a factor's rows (or columns), ``log Σ_i exp(M_ij/ρ + inc_i)``.
Done directly that is an ``exp`` of the whole ``H_a × H_b`` matrix per message and sweep.  Here each
pair's factor is exponentiated once per call, scaled so that nothing overflows,

    exp(M_ij / ρ) = exp(r_i) · E_ij · exp(c_j),   r_i = max_j M_ij/ρ,   c_j = max_i (M_ij/ρ − r_i),

(``0 ≤ E_ij ≤ 1``, a 1 in every row and column; far below, E underflows to 0), and each sweep's messages in both directions are
matrix-vector products with ``E``, read once for both (:func:`pair_messages`).  Where a column's sum underflows in
float32 (its terms all below ~1e-30: a hypothesis far below the others) that column is summed
directly (:func:`log_marginal_over_rows`, the plain reference the tests compare it with).  On the
demo team BP took 10.2 s of the run before, 2.1 s after (cProfile, 8 sweeps per update).

Memory: ``E`` is a float32 copy of its pair matrix, so keeping every pair's ``E`` for the whole call
doubles the pair memory (a building100 team of 12 on coarse units: 855 MB of matrices and 855 MB of
``E``, the run's peak).  :func:`team_bp` therefore keeps ``E`` only up to ``max_exp_bytes``; a pair
beyond is exponentiated again block by block in every sweep (:func:`exp_factor` with ``keep=False``,
:meth:`ExpFactor.rows`), one block of about 1 MB at a time.  The blocks hold the very values the kept
``E`` would (the same float32 operations on each element), and the products are taken on blocks of
the same rows, so the messages are the same to the bit (tests/test_bp.py); it costs one ``exp`` of the
matrix per sweep (about 4 ms for 1,800 x 1,800 here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
from threadpoolctl import ThreadpoolController

__all__ = ["ExpFactor", "exp_factor", "factored_message", "log_marginal_over_rows", "pair_messages", "team_bp"]

_TINY = np.float32(1e-30)  # a column sum below this is recomputed directly (float32 keeps ~1e-38)
_BLOCK_FLOATS = 1 << 18  # pair_messages: rows of E per block, about 1 MB of float32
_BLAS = None  # threadpoolctl's controller, made on first use


def log_marginal_over_rows(F: np.ndarray, inc: np.ndarray) -> np.ndarray:
    """``log Σ_i exp(F[i, j] + inc[i])`` for every column j (float32; the max is taken out first)."""
    G = F + inc[:, None]
    top = G.max(axis=0)
    safe = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.exp(G - safe).sum(axis=0)) + safe


@dataclass(frozen=True, slots=True)
class ExpFactor:
    """``exp(M / ρ) = diag(exp r) · E · diag(exp c)`` for one (H_a, H_b) pair factor ``M`` (float32).

    ``M`` is kept for the columns that underflow, ``scale`` is 1/ρ, ``r`` (H_a,) and ``c`` (H_b,)
    the offsets; rows or columns of ``M`` that are all −inf get ``E = 0`` and an offset 0.  ``E`` is
    None when it is not kept (:func:`exp_factor` ``keep=False``): :meth:`rows` then computes a block of
    it from ``M`` when asked."""

    M: np.ndarray
    scale: np.float32
    E: np.ndarray | None
    r: np.ndarray
    c: np.ndarray

    @property
    def T(self) -> "ExpFactor":
        """The same factor seen from the other member (``M`` transposed; no copy)."""
        return ExpFactor(self.M.T, self.scale, None if self.E is None else self.E.T, self.c, self.r)

    @property
    def shape(self) -> tuple[int, int]:
        return self.M.shape

    def rows(self, start: int, stop: int, out: np.ndarray | None = None) -> np.ndarray:
        """Rows ``start:stop`` of ``E``: a view of the kept ``E``, or, when it is not kept,
        ``exp(M[start:stop]·scale − r − c)`` computed into ``out`` (a C-contiguous float32 buffer of
        at least that many rows; None: a new array) with the operations of :func:`exp_factor`, so
        every value is the one the kept ``E`` would hold."""
        if self.E is not None:
            return self.E[start:stop]
        block = self.M[start:stop]
        n = block.shape[0]
        G = np.empty(block.shape, np.float32) if out is None else out[:n]
        if self.scale != 1.0:
            np.multiply(block, self.scale, out=G)
        else:
            G[...] = block
        with np.errstate(invalid="ignore"):
            G -= self.r[start:stop, None]
            G -= self.c[None, :]
        return np.exp(G, out=G)


def exp_factor(M: np.ndarray, rho: float = 1.0, *, keep: bool = True) -> ExpFactor:
    """Exponentiate the pair factor ``M`` (scaled by 1/ρ) once, as :class:`ExpFactor`.

    ``keep=False``: only the offsets ``r`` and ``c`` are computed (block by block, no copy of ``M``)
    and ``E`` is not stored; :meth:`ExpFactor.rows` makes its blocks when they are needed."""
    M = np.asarray(M, dtype=np.float32)
    if M.ndim != 2:
        raise ValueError(f"a pair factor must be a matrix, got shape {M.shape}")
    scale = np.float32(1.0 / rho)
    if not keep and M.size:
        return _offsets_only(M, scale)
    G = M * scale if rho != 1.0 else M.copy()
    with np.errstate(invalid="ignore"):
        r = G.max(axis=1) if G.shape[1] else np.zeros(G.shape[0], np.float32)
        r = np.where(np.isfinite(r), r, np.float32(0)).astype(np.float32)
        G -= r[:, None]
        c = G.max(axis=0) if G.shape[0] else np.zeros(G.shape[1], np.float32)
        c = np.where(np.isfinite(c), c, np.float32(0)).astype(np.float32)
        G -= c[None, :]
    np.exp(G, out=G)
    return ExpFactor(M, scale, G, r, c)


def _offsets_only(M: np.ndarray, scale: np.float32) -> ExpFactor:
    """:func:`exp_factor` without ``E``: ``r`` and ``c`` from blocks of rows of ``M`` (the row maxima
    and the column maxima are exact, so they equal the whole-matrix ones)."""
    n_rows, n_cols = M.shape
    step = max(16, _BLOCK_FLOATS // n_cols)
    buf = np.empty((min(step, n_rows), n_cols), np.float32)
    r = np.empty(n_rows, np.float32)
    c = np.full(n_cols, -np.inf, np.float32)
    with np.errstate(invalid="ignore"):
        for k in range(0, n_rows, step):
            G = buf[:min(step, n_rows - k)]
            if scale != 1.0:
                np.multiply(M[k:k + step], scale, out=G)
            else:
                G[...] = M[k:k + step]
            rk = G.max(axis=1)
            rk = np.where(np.isfinite(rk), rk, np.float32(0))
            r[k:k + step] = rk
            G -= rk[:, None]
            np.maximum(c, G.max(axis=0), out=c)
        c = np.where(np.isfinite(c), c, np.float32(0)).astype(np.float32)
    return ExpFactor(M, scale, None, r, c)


def _weights(offset: np.ndarray, inc: np.ndarray) -> tuple[np.ndarray, float]:
    """``exp(offset + inc − v*)`` and ``v*``, the largest ``offset + inc`` (zeros and −inf: no support)."""
    v = offset + np.asarray(inc, dtype=np.float32)
    top = float(v.max(initial=-np.inf))
    if not np.isfinite(top):
        return np.zeros_like(v), -np.inf
    return np.exp(v - np.float32(top)), top


def _finish(s: np.ndarray, offset: np.ndarray, top: float, M: np.ndarray, scale, inc: np.ndarray) -> np.ndarray:
    """``offset + v* + log s``; where ``s`` underflowed, the plain sum over ``M`` (rows: the summed axis)."""
    if not np.isfinite(top):
        return np.full(len(s), -np.inf, dtype=np.float32)
    low = s < _TINY
    out = offset + np.float32(top) + np.log(np.maximum(s, _TINY))
    if low.any():
        cols = np.flatnonzero(low)
        out[cols] = log_marginal_over_rows(M[:, cols] * scale, np.asarray(inc, dtype=np.float32))
    return out


def factored_message(f: ExpFactor, inc: np.ndarray) -> np.ndarray:
    """``log Σ_i exp(M[i, j]/ρ + inc[i])`` for every column j, from the exponentiated factor ``f``:
    ``c_j + v* + log Σ_i E_ij exp(r_i + inc_i − v*)`` (``v*`` the largest ``r_i + inc_i``); the
    columns whose sum underflows are summed directly (:func:`log_marginal_over_rows`)."""
    w, top = _weights(f.r, inc)
    if f.E is not None:
        return _finish(w @ f.E, f.c, top, f.M, f.scale, inc)
    n_rows, n_cols = f.shape
    s = np.zeros(n_cols, dtype=np.float32)
    step = max(16, _BLOCK_FLOATS // max(n_cols, 1))
    buf = np.empty((min(step, n_rows), n_cols), np.float32)
    for k in range(0, n_rows, step):
        s += w[k:k + step] @ f.rows(k, k + step, buf)
    return _finish(s, f.c, top, f.M, f.scale, inc)


def pair_messages(f: ExpFactor, inc_rows: np.ndarray, inc_cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both messages of a pair in one pass over ``E``: ``factored_message(f, inc_rows)`` (over the
    rows, to the columns' member) and ``factored_message(f.T, inc_cols)`` (the other way).

    ``E`` is read in blocks of rows of about 1 MB, each block used for both products while it is in
    the cache, with one BLAS thread: a pair matrix is read from memory once per sweep instead of
    twice, and OpenBLAS's threads, which spin while another process holds a core, are not woken
    (a 2,000 x 2,000 product took 5-8 ms instead of 0.6 ms on this 2-core machine while a test
    suite ran beside it).  A factor whose ``E`` is not kept is exponentiated block by block into one
    buffer (:meth:`ExpFactor.rows`), the same blocks with the same values."""
    w_r, top_r = _weights(f.r, inc_rows)
    w_c, top_c = _weights(f.c, inc_cols)
    n_rows, n_cols = f.shape
    s_cols = np.zeros(n_cols, dtype=np.float32)
    s_rows = np.empty(n_rows, dtype=np.float32)
    step = max(16, _BLOCK_FLOATS // max(n_cols, 1))
    buf = None if f.E is not None else np.empty((min(step, n_rows), n_cols), np.float32)
    with _one_blas_thread():
        for k in range(0, n_rows, step):
            block = f.rows(k, k + step, buf)
            s_cols += w_r[k:k + step] @ block
            s_rows[k:k + step] = block @ w_c
    return (_finish(s_cols, f.c, top_r, f.M, f.scale, inc_rows),
            _finish(s_rows, f.r, top_c, f.M.T, f.scale, inc_cols))


def _one_blas_thread():
    """A context that holds the BLAS libraries to one thread (:mod:`threadpoolctl`)."""
    global _BLAS
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def team_bp(unary: Mapping[str, np.ndarray], factors: Mapping[tuple[str, str], np.ndarray],
            msgs: Mapping[tuple[str, str], np.ndarray], *, rho: float | Mapping[tuple[str, str], float] = 1.0, damping: float = 0.5,
            iterations: int = 8, tolerance_nats: float = 1e-3, max_exp_bytes: int | None = None) -> tuple[dict, dict]:
    """Tree-reweighted (fractional) loopy BP in the log domain over a team graph.

    Parameters
    ----------
    unary : member -> (H_a,) log unary ``u_a``
    factors : (a, b) -> (H_a, H_b) log pair factor ``M_ab``, once per pair (``M_ba = M_abᵀ``; both
        directions of the edge carry messages)
    msgs : (a, b) -> (H_b,) the messages a → b to start from (warm start; zeros if new)
    rho : ρ, the edge weight (1: plain loopy BP): one for every edge, or a mapping (a, b) -> ρ_ab with
        the pairs of ``factors`` as keys (per-edge weights; ρ_ab of the pair for both directions)
    damping, iterations, tolerance_nats : λ, the sweeps at most, the early stop
    max_exp_bytes : the most bytes of exponentiated factors ``E`` kept for the call (None: every
        pair's); the pairs, in the order of ``factors``, keep theirs while the total fits, the others are
        exponentiated again block by block in every sweep (:func:`exp_factor` ``keep=False``): the same
        messages to the bit, less memory, more time (module notes).  Only a C-contiguous float32
        factor is left unkept (another is converted, and its ``E`` kept).

    The update (Wainwright, Jaakkola & Willsky 2003, uniform edge weight ρ)::

        m_ab(x_b) ← λ m_ab + (1 − λ) norm log Σ_xa exp(M_ab(x_a, x_b)/ρ + u_a(x_a)
                                                      + ρ Σ_{c ≠ b} m_ca(x_a) − (1 − ρ) m_ba(x_a))
        belief_a = u_a + ρ Σ_c m_ca

    (each message normalised to a maximum of 0).  With ρ = 1 it is sum-product BP, exact on a tree;
    on a loopy graph BP counts the same evidence again round each loop and its beliefs are too sure
    (one mode of a near-symmetric team takes all the mass); ρ < 1 (ρ = 2/n is the edge appearance
    probability of a spanning tree of the complete graph on n members) counts each edge as the
    fraction of spanning trees it lies in.  Each factor is exponentiated once per call
    (:func:`exp_factor`); each sweep's two messages of a pair are :func:`pair_messages`.

    Returns
    -------
    msgs : dict, the new messages;  incoming : dict, member -> (H_a,) ``ρ Σ_c m_ca``, so that the
    belief is ``u_a + incoming[a]`` (log, not normalised).  With per-edge weights every ρ above is the
    edge's own: ``M_ab/ρ_ab``, ``Σ_c ρ_ca m_ca``, ``(1 − ρ_ab) m_ba``.
    """
    pairs = {}
    if isinstance(rho, Mapping):
        w = {}
        for (a, b) in factors:
            r = float(rho[(a, b)] if (a, b) in rho else rho[(b, a)])
            w[(a, b)] = w[(b, a)] = r
    else:
        w = None
    budget = np.inf if max_exp_bytes is None else float(max_exp_bytes)
    for (a, b), M in factors.items():
        if (b, a) in factors:
            raise ValueError(f"pair ({a!r}, {b!r}) given twice: give each pair's factor once")
        lazy = (isinstance(M, np.ndarray) and M.dtype == np.float32 and M.ndim == 2 and M.flags.c_contiguous
                and M.nbytes > budget)
        budget -= 0 if lazy else getattr(M, "nbytes", 0)
        pairs[(a, b)] = exp_factor(M, rho if w is None else w[(a, b)], keep=not lazy)
    edges = [e for a, b in pairs for e in ((a, b), (b, a))]
    if w is None:
        w = {e: float(rho) for e in edges}
    size = {a: n for (a, b), f in pairs.items() for a, n in ((a, f.shape[0]), (b, f.shape[1]))}
    msgs = {e: np.asarray(msgs[e]) if e in msgs else np.zeros(size[e[1]]) for e in edges}
    into = {a: [e for e in edges if e[1] == a] for a in unary}

    def incoming_but(a, b):  # what a sends b: its unary and every message into a but b's
        inc = unary[a] + sum((w[e] * msgs[e] for e in into[a] if e[0] != b), 0.0)
        return inc - (1.0 - w[(b, a)]) * msgs[(b, a)] if w[(b, a)] != 1.0 else inc

    for _ in range(iterations):
        new, change = {}, 0.0
        for (a, b), f in pairs.items():
            both = pair_messages(f, incoming_but(a, b), incoming_but(b, a))
            for e, mm in zip(((a, b), (b, a)), both):
                top = mm.max(initial=-np.inf)
                mm = mm - top if np.isfinite(top) else np.zeros_like(mm)  # no support at all: no message
                new[e] = damping * msgs[e] + (1 - damping) * mm
                change = max(change, float(np.max(np.abs(new[e] - msgs[e]), initial=0.0)))
        msgs.update(new)
        if change < tolerance_nats:  # warm-started messages settle in a few sweeps
            break
    incoming = {a: np.asarray(sum((w[e] * msgs[e] for e in into[a]), np.zeros(len(unary[a]))), float) for a in unary}
    return msgs, incoming
