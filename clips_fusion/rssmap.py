"""RSS map (Section IV-A): the simulated path loss between every pair of accessible cells.

Glossary (the paper's symbols)
------------------------------
N        number of accessible cells (grid points); the *cell index* of :mod:`clips_fusion.floorplan`
L[u, v]  simulated path loss in dB from point u (a peer, the transmitter) to point v (node j)
         -- the paper's M x (N - 1) map: the diagonal u = v is never used.
d        distance in metres between two cell centres

Two sources of L:

* :func:`model_pathloss_db` -- the ITU-R P.1238 indoor model at 2.4 GHz on one floor with the
  reference distance 1 m, ``L(d) = 39.6 + 30 log10(d)`` dB, plus a multi-wall term of
  ``wall_loss_db`` per wall crossed on the straight segment between the two cell centres;
* a ray tracer's matrix in a ``.npy`` / ``.npz`` file (:func:`load_pathloss_file`).

:class:`RssMap` holds L in a form a phone keeps after downloading the map: for every column v the
values ``L[u, v]`` (u != v) sorted ascending, the rank of every u in that order, and a coarse
bucket table.  Building it is done once; a query (:func:`clips_fusion.matching.feasible_points`)
then finds every peer's candidate interval in every column by binary search and never re-sorts.

Memory: ``N (N - 1)`` stored values (``dtype``: float64 8 B, float32 4 B, float16 2 B) plus
``N^2`` ranks (uint16 when N <= 65535, else uint32) plus ``N (B + 1)`` bucket counts (B <= 4096
buckets, about N / 4).  Measured for N = 10,292 (benchmarks/bench_matching.py --big): 689 MB
with float32 (peak 1.14 GB while building from the model), 477 MB with float16.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pdr.atomic import output_file_target
from pdr.errors import FloorplanError, FormatError, InputNotFoundError, warn

from .floorplan import WALL, FloorPlan

_FORMAT_VERSION = 2
_STORAGE_DTYPES = {"float16": np.float16, "float32": np.float32, "float64": np.float64}


# --------------------------------------------------------------------------------------------
# the propagation model
# --------------------------------------------------------------------------------------------
MAX_MODEL_DB = 10_000.0  # PathLossModel: no term of a floor's path loss is anywhere near this


@dataclass(frozen=True)
class PathLossModel:
    """ITU-R P.1238 indoor path loss with a multi-wall term.

    ``L(d, w) = pl0_db + exponent_db * log10(max(d, min_distance_m)) + wall_loss_db * min(w, max_walls)``

    Parameters
    ----------
    pl0_db : float
        Loss at the 1 m reference distance, dB (39.6 dB at 2.4 GHz: 20 log10(f_MHz) - 28).
    exponent_db : float
        Distance power loss coefficient, dB per decade (30 = path loss exponent 3, P.1238 offices).
    min_distance_m : float
        Distances below this are clamped to it (the model holds for d >= 1 m).
    wall_loss_db : float
        Loss per wall crossed, dB (a run of consecutive wall cells is one wall).
    max_walls : int or None
        Cap on the number of walls counted; None for no cap.
    """

    pl0_db: float = 39.6
    exponent_db: float = 30.0
    min_distance_m: float = 1.0
    wall_loss_db: float = 4.0
    max_walls: int | None = None

    def __post_init__(self):
        for name in ("pl0_db", "exponent_db"):
            v = getattr(self, name)
            if not (math.isfinite(v) and abs(v) <= MAX_MODEL_DB):
                raise ValueError(f"{name} = {v!r} must be a finite number of dB within ±{MAX_MODEL_DB:,g}")
        if not (math.isfinite(self.min_distance_m) and self.min_distance_m > 0):
            raise ValueError(f"min_distance_m = {self.min_distance_m!r} must be a positive number of metres")
        if not (math.isfinite(self.wall_loss_db) and 0 <= self.wall_loss_db <= MAX_MODEL_DB):
            raise ValueError(f"wall_loss_db = {self.wall_loss_db!r} must be in [0, {MAX_MODEL_DB:,g}] dB")
        if self.max_walls is not None and (int(self.max_walls) != self.max_walls or self.max_walls < 0):
            raise ValueError(f"max_walls = {self.max_walls!r} must be None or an integer >= 0")

    def pathloss_db(self, distance_m, walls=0) -> np.ndarray:
        """Path loss for distances (m) and wall counts (broadcast)."""
        d = np.maximum(np.asarray(distance_m, dtype=float), self.min_distance_m)
        w = np.asarray(walls, dtype=float)
        if self.max_walls is not None:
            w = np.minimum(w, self.max_walls)
        return self.pl0_db + self.exponent_db * np.log10(d) + self.wall_loss_db * w


def _line_offsets(dr: int, dc: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells (row, col offsets) visited by the segment from (0, 0) to (dr, dc) between cell centres.

    One sample per unit step of the major axis (n = max(|dr|, |dc|) steps, rounding half up): the
    samples take every integer value of both coordinates in between, so a wall that is a
    4-connected line of cells is never jumped over.
    """
    n = max(abs(dr), abs(dc))
    k = np.arange(n + 1)
    rr = np.floor(k * (dr / n) + 0.5).astype(np.int64)
    cc = np.floor(k * (dc / n) + 0.5).astype(np.int64)
    return rr, cc


def count_walls_reference(floorplan: FloorPlan, a_rc, b_rc) -> int:
    """Walls crossed on the segment between the centres of cells a and b (plain loop; tests).

    A wall is a run of consecutive WALL cells along the sampled cells of :func:`_line_offsets`.
    """
    (r0, c0), (r1, c1) = (int(a_rc[0]), int(a_rc[1])), (int(b_rc[0]), int(b_rc[1]))
    if (r0, c0) == (r1, c1):
        return 0
    rr, cc = _line_offsets(r1 - r0, c1 - c0)
    walls, inside = 0, False
    for r, c in zip(rr, cc):
        w = floorplan.grid[r0 + r, c0 + c] == WALL
        if w and not inside:
            walls += 1
        inside = w
    return walls


def wall_counts(floorplan: FloorPlan, progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """(N, N) uint8 number of walls crossed between every pair of accessible cells (symmetric).

    Vectorised per displacement (dr, dc): all source cells with that displacement share the same
    sampled offsets, so one gather over the flattened wall image counts the wall entries of all
    those pairs at once.  Counts above 255 saturate.
    """
    grid = floorplan.grid
    n_rows, n_cols = grid.shape
    wall = (grid == WALL).ravel()
    idx = floorplan.index_grid
    n = floorplan.n_accessible
    out = np.zeros((n, n), dtype=np.uint8)
    rows_present = np.flatnonzero((idx >= 0).any(axis=1))
    cols_present = np.flatnonzero((idx >= 0).any(axis=0))
    if n < 2:
        return out
    span_r = int(rows_present[-1] - rows_present[0])
    span_c = int(cols_present[-1] - cols_present[0])
    displacements = [(dr, dc) for dr in range(0, span_r + 1) for dc in range(-span_c, span_c + 1) if dr > 0 or dc > 0]
    for i, (dr, dc) in enumerate(displacements):
        # sources (r, c) with (r + dr, c + dc) inside the grid
        r_lo, r_hi = 0, n_rows - dr
        c_lo, c_hi = max(0, -dc), min(n_cols, n_cols - dc)
        if r_hi <= r_lo or c_hi <= c_lo:
            continue
        a = idx[r_lo:r_hi, c_lo:c_hi]
        b = idx[r_lo + dr : r_hi + dr, c_lo + dc : c_hi + dc]
        ok = (a >= 0) & (b >= 0)
        if not ok.any():
            continue
        ii, jj = np.nonzero(ok)
        src = a[ii, jj]
        dst = b[ii, jj]
        rr, cc = _line_offsets(dr, dc)
        if len(rr) > 2 and wall.any():
            flat0 = (ii + r_lo) * n_cols + (jj + c_lo)
            offs = rr[1:-1] * n_cols + cc[1:-1]  # source and target cells are accessible
            w = wall[flat0[:, None] + offs[None, :]]
            entries = w[:, 0].astype(np.int64) + (w[:, 1:] & ~w[:, :-1]).sum(axis=1)
            cnt = np.minimum(entries, 255).astype(np.uint8)
            out[src, dst] = cnt
            out[dst, src] = cnt
        if progress is not None and (i % 256 == 0 or i == len(displacements) - 1):
            progress(i + 1, len(displacements))
    return out


def model_pathloss_db(
    floorplan: FloorPlan,
    model: PathLossModel | None = None,
    dtype=np.float32,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """(N, N) path loss L[u, v] in dB between the accessible cells of ``floorplan``.

    ``L[u, v] = pl0 + exponent * log10(max(d_uv, d_min)) + wall_loss * min(w_uv, max_walls)``
    (ITU-R P.1238 at 2.4 GHz plus a multi-wall term), d_uv the distance between cell centres in
    metres and w_uv the walls crossed on that segment (:func:`wall_counts`).  Symmetric; the
    diagonal is ``pl0 + exponent * log10(d_min)``.

    Parameters
    ----------
    floorplan : FloorPlan
    model : PathLossModel, optional
        Defaults to ``PathLossModel()``.
    dtype : numpy float dtype
        Result dtype (float32 by default: N = 10,000 takes 400 MB).
    progress : callable(done, total), optional
        Called while the wall counts are computed.
    """
    model = model or PathLossModel()
    dtype = np.dtype(dtype)
    if dtype.kind != "f":
        raise ValueError(f"dtype = {dtype} must be a floating dtype (float16, float32 or float64)")
    n = floorplan.n_accessible
    xy = floorplan.cell_xy_m
    walls = wall_counts(floorplan, progress) if model.wall_loss_db > 0 else None
    out = np.empty((n, n), dtype=dtype)
    chunk = max(1, 4_000_000 // max(n, 1))
    for i0 in range(0, n, chunk):
        i1 = min(n, i0 + chunk)
        d = np.hypot(xy[i0:i1, None, 0] - xy[None, :, 0], xy[i0:i1, None, 1] - xy[None, :, 1])
        w = 0 if walls is None else walls[i0:i1]
        out[i0:i1] = model.pathloss_db(d, w)
    return out


# --------------------------------------------------------------------------------------------
# the map object
# --------------------------------------------------------------------------------------------
def _index_dtype(n: int):
    return np.uint16 if n <= np.iinfo(np.uint16).max else np.uint32


def map_nbytes(n: int, dtype=np.float32) -> int:
    """Bytes of the :class:`RssMap` of ``n`` cells: N (N-1) values of ``dtype`` plus N^2 ranks."""
    return n * max(n - 1, 0) * np.dtype(dtype).itemsize + n * n * np.dtype(_index_dtype(n)).itemsize


def physical_memory_bytes() -> int | None:
    """This computer's physical memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def map_memory_problem(n: int, dtype=np.float32) -> str | None:
    """Why the RSS map of ``n`` accessible cells cannot be built here (it alone would exceed the physical
    memory), or None; the message says what it needs and has, the caller adds what to change."""
    need, have = map_nbytes(n, dtype), physical_memory_bytes()
    if have is None or need <= have:
        return None
    return (f"the RSS map of its {n:,} accessible cells needs about {need / 1e9:,.1f} GB of memory ({np.dtype(dtype).name}), "
            f"more than this computer's {have / 1e9:.1f} GB")


class RssMap:
    """Path-loss map with a per-column sorted index (built once; read-only afterwards).

    Attributes
    ----------
    n : int
        Number of points N.
    sorted_db : (N, N-1) array
        Row v holds ``L[u, v]`` for u != v, ascending (ties by u).
    rank : (N, N) unsigned int array
        ``rank[v, u]`` is the position of u in row v of ``sorted_db``; ``rank[v, v] = N - 1``.
    diag_db : (N,) array
        ``L[v, v]`` (not used by the matching).
    bucket_edges : (B+1,) float64
        Global value edges; ``bucket_cum[b, v]`` = number of entries of row v below ``bucket_edges[b]``.
    refine_steps : int
        Binary-search steps that locate a value inside one bucket of any row.
    cell_rc : (N, 2) int array or None
        (row, col) of every point on the floor plan, when known.
    symmetric : bool
        L[u, v] == L[v, u] off the diagonal (the model map; rows are then read as columns).
    meta : dict
        Provenance: model parameters, cache key, floor-plan name, cell size.

    Build with :meth:`from_matrix` or :func:`build_rssmap`; do not construct directly.
    """

    def __init__(self, sorted_db, rank, diag_db, bucket_edges, bucket_cum, refine_steps, cell_rc=None, meta=None,
                 symmetric: bool = False):
        self.symmetric = bool(symmetric)
        self.sorted_db = sorted_db
        self.rank = rank
        self.diag_db = diag_db
        self.bucket_edges = bucket_edges
        self.bucket_cum = bucket_cum
        self.refine_steps = int(refine_steps)
        self.cell_rc = cell_rc
        self.meta = dict(meta or {})
        for a in (sorted_db, rank, diag_db, bucket_edges, bucket_cum, cell_rc):
            if a is not None:
                a.setflags(write=False)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_matrix(
        cls,
        pathloss_db,
        dtype=None,
        cell_rc=None,
        meta: dict | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> "RssMap":
        """Index an (N, N) path-loss matrix L[u, v] (dB).

        Parameters
        ----------
        pathloss_db : (N, N) array_like
            Off-diagonal entries must be finite; the diagonal is ignored by the matching.
        dtype : float dtype, optional
            Storage of the values: float64, float32 or float16.  Default: L's own float dtype
            (so queries see exactly the values of L), float64 for integer input.
        cell_rc : (N, 2) array_like, optional
            (row, col) of each point on its floor plan.
        progress : callable(done, total), optional
        """
        L = np.asarray(pathloss_db)
        if L.ndim != 2 or L.shape[0] != L.shape[1] or L.shape[0] == 0:
            raise ValueError(f"pathloss_db must be a non-empty square (N, N) array, got shape {L.shape}")
        if dtype is None:
            dtype = L.dtype if L.dtype.kind == "f" else np.float64
        dtype = np.dtype(dtype)
        if dtype not in (np.dtype(np.float16), np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError(f"dtype = {dtype} must be float16, float32 or float64")
        n = L.shape[0]
        idt = _index_dtype(n)
        sorted_db = np.empty((n, max(n - 1, 0)), dtype=dtype)
        rank = np.empty((n, n), dtype=idt)
        with np.errstate(over="ignore"):  # the diagonal (a point to itself) is not used as a path loss
            diag = np.array(np.diagonal(L), dtype=dtype)
        chunk = max(1, 2_000_000 // n)
        ar = np.arange(n)
        symmetric = True
        for v0 in range(0, n, chunk):
            v1 = min(n, v0 + chunk)
            with np.errstate(over="ignore"):  # a value too large for dtype is inf, refused just below
                block = np.array(L[:, v0:v1].T, dtype=dtype)  # (c, N): row = column v of L
            rows = np.arange(v1 - v0)
            off = np.ones_like(block, dtype=bool)
            off[rows, ar[v0:v1]] = False
            if not np.isfinite(block[off]).all():
                bad = np.argwhere(~np.isfinite(block) & off)[0]
                was = float(np.asarray(L[bad[1], bad[0] + v0], dtype=np.float64))
                if math.isfinite(was):  # finite before the cast: too large for the storage dtype
                    raise ValueError(
                        f"pathloss_db[{bad[1]}, {bad[0] + v0}] = {was:g} dB does not fit in {np.dtype(dtype).name} "
                        f"(at most {float(np.finfo(dtype).max):g}); a real floor's path losses are below 1,000 dB: "
                        f"check the model or the matrix" + (", or store float32" if np.dtype(dtype).itemsize < 4 else ""))
                raise ValueError(
                    f"pathloss_db[{bad[1]}, {bad[0] + v0}] = {float(block[bad[0], bad[1]])!r}: off-diagonal path losses must be finite"
                )
            if symmetric:
                with np.errstate(over="ignore"):
                    sym_block = np.array(L[v0:v1, :], dtype=dtype)
                sym_block[rows, ar[v0:v1]] = block[rows, ar[v0:v1]]
                symmetric = bool(np.array_equal(sym_block, block, equal_nan=True))
            block[rows, ar[v0:v1]] = np.inf  # the diagonal sorts last
            order = np.argsort(block, axis=1, kind="stable")
            sorted_db[v0:v1] = np.take_along_axis(block, order[:, : n - 1], axis=1)
            rk = np.empty((v1 - v0, n), dtype=idt)
            np.put_along_axis(rk, order, np.broadcast_to(ar.astype(idt), order.shape), axis=1)
            rank[v0:v1] = rk
            if progress is not None:
                progress(v1, n)
        edges, cum, steps = _bucket_index(sorted_db)
        if cell_rc is not None:
            cell_rc = np.asarray(cell_rc, dtype=np.int64)
            if cell_rc.shape != (n, 2):
                raise ValueError(f"cell_rc must have shape ({n}, 2), got {cell_rc.shape}")
        return cls(sorted_db, rank, diag, edges, cum, steps, cell_rc, meta, symmetric)

    # ---------------------------------------------------------------- access
    @property
    def n(self) -> int:
        return int(self.rank.shape[0])

    @property
    def dtype(self) -> np.dtype:
        return self.sorted_db.dtype

    @property
    def nbytes(self) -> int:
        """Memory held by the map's arrays, bytes."""
        arrays = (self.sorted_db, self.rank, self.diag_db, self.bucket_edges, self.bucket_cum, self.cell_rc)
        return int(sum(a.nbytes for a in arrays if a is not None))

    def pathloss_db(self, u, v) -> np.ndarray:
        """L[u, v] (broadcast over index arrays), as float64."""
        u = np.asarray(u, dtype=np.int64)
        v = np.asarray(v, dtype=np.int64)
        u, v = np.broadcast_arrays(u, v)
        if u.size and (min(u.min(), v.min()) < 0 or max(u.max(), v.max()) >= self.n):
            raise IndexError(f"point index out of range 0..{self.n - 1}")
        shape = u.shape
        u, v = u.reshape(-1), v.reshape(-1)
        if self.n == 1:
            out = np.full(u.shape, float(self.diag_db[0]))
        else:
            rk = self.rank[v, u].astype(np.int64)  # rank[v, v] = N - 1: one past the row
            np.minimum(rk, self.n - 2, out=rk)
            out = self.sorted_db[v, rk].astype(np.float64)
            same = u == v
            if same.any():
                out[same] = self.diag_db[v[same]]
        out = out.reshape(shape)
        return out[()] if out.ndim == 0 else out

    def column(self, v: int) -> np.ndarray:
        """Column v of L: ``L[:, v]`` (N,) float64, the path loss from every point to point v."""
        v = int(v)
        if not 0 <= v < self.n:
            raise IndexError(f"point index {v} out of range 0..{self.n - 1}")
        out = np.empty(self.n, dtype=np.float64)
        rk = self.rank[v].astype(np.int64)
        if self.n > 1:
            out[:] = self.sorted_db[v][np.minimum(rk, self.n - 2)]
        out[v] = self.diag_db[v]
        return out

    def row(self, u: int) -> np.ndarray:
        """Row u of L: ``L[u, :]`` (N,) float64, the path loss from point u to every point."""
        u = int(u)
        if not 0 <= u < self.n:
            raise IndexError(f"point index {u} out of range 0..{self.n - 1}")
        if self.symmetric:
            return self.column(u)
        if self.n == 1:
            return self.diag_db.astype(np.float64)
        rk = self.rank[:, u].astype(np.int64)
        np.minimum(rk, self.n - 2, out=rk)
        out = self.sorted_db[np.arange(self.n), rk].astype(np.float64)
        out[u] = self.diag_db[u]
        return out

    def matrix(self) -> np.ndarray:
        """The full (N, N) matrix L in the storage dtype (N^2 values: for small maps)."""
        out = np.empty((self.n, self.n), dtype=self.dtype)
        for v in range(self.n):
            out[:, v] = self.column(v)
        return out

    # ---------------------------------------------------------------- files
    def save(self, path) -> Path:
        """Write the map (values, index, provenance) to an uncompressed ``.npz``, atomically."""
        path = Path(path)
        arrays = dict(
            format_version=np.array(_FORMAT_VERSION),
            sorted_db=self.sorted_db,
            rank=self.rank,
            diag_db=self.diag_db,
            bucket_edges=self.bucket_edges,
            bucket_cum=self.bucket_cum,
            refine_steps=np.array(self.refine_steps),
            meta_json=np.array(json.dumps(self.meta, sort_keys=True)),
            symmetric=np.array(self.symmetric),
        )
        if self.cell_rc is not None:
            arrays["cell_rc"] = self.cell_rc
        path = output_file_target(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp.npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            # mkstemp creates 0600; the map gets the usual mode of a result file (0666 less the umask)
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(tmp, 0o666 & ~mask)
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
        return path

    @classmethod
    def load(cls, path) -> "RssMap":
        """Read a map written by :meth:`save`.  Raises FormatError for anything else."""
        path = Path(path)
        if not path.exists():
            raise InputNotFoundError("no such RSS map file", path)
        if path.is_dir():
            raise FormatError("is a folder; give the RSS map's .npz file (written by `clips rssmap`)", path)
        try:
            with open(path, "rb") as fh:
                magic = fh.read(6)
        except OSError as e:
            raise FormatError(f"cannot read the RSS map ({e.strerror or e})", path) from None
        if magic == b"\x93NUMPY":  # one array: a ray tracer's matrix, not an indexed map
            raise FormatError("is a single .npy array, not an RSS map of `clips rssmap`; if it is a ray tracer's "
                              "path-loss matrix, build the map with `clips rssmap FLOORPLAN --matrix FILE --out MAP.npz`",
                              path)
        if not magic.startswith(b"PK"):
            raise FormatError("cannot read the RSS map (not an .npz archive); rebuild it with `clips rssmap`", path)
        try:
            with np.load(path, allow_pickle=False) as z:
                if "sorted_db" not in z.files or "rank" not in z.files:
                    raise FormatError(
                        "not an RSS map written by `clips rssmap` (no sorted_db/rank arrays); "
                        "a ray tracer's matrix is read with load_pathloss_file / `clips rssmap --matrix`",
                        path,
                    )
                version = int(z["format_version"]) if "format_version" in z.files else None
                if version != _FORMAT_VERSION:
                    raise FormatError(f"RSS map format version {version}, expected {_FORMAT_VERSION}; rebuild it", path)
                m = cls(
                    z["sorted_db"],
                    z["rank"],
                    z["diag_db"],
                    z["bucket_edges"],
                    z["bucket_cum"],
                    int(z["refine_steps"]),
                    z["cell_rc"] if "cell_rc" in z.files else None,
                    json.loads(str(z["meta_json"])),
                    bool(z["symmetric"]) if "symmetric" in z.files else False,
                )
        except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError) as e:
            if isinstance(e, FormatError):
                raise
            raise FormatError(f"cannot read the RSS map ({e}); rebuild it with `clips rssmap`", path) from None
        n = m.rank.shape[0] if m.rank.ndim == 2 else -1
        if m.rank.shape != (n, n) or m.sorted_db.shape != (n, max(n - 1, 0)) or m.diag_db.shape != (n,):
            raise FormatError("inconsistent array shapes in the RSS map; rebuild it", path)
        return m


def _bucket_index(sorted_db: np.ndarray):
    """Global bucket edges, (B+1, N) counts of each row below each edge, and search steps per bucket."""
    n, k = sorted_db.shape
    cdt = _index_dtype(k + 1)
    if k == 0:
        return np.array([0.0, 1.0]), np.zeros((2, n), dtype=cdt), 0
    vmin = float(sorted_db[:, 0].min())
    vmax = float(sorted_db[:, -1].max())
    n_buckets = int(np.clip(k // 4, 1, 4096)) if vmax > vmin else 1
    edges = np.linspace(vmin, vmax, n_buckets + 1)
    edges[0] = vmin
    edges[-1] = np.nextafter(vmax, np.inf)
    cum = np.empty((n_buckets + 1, n), dtype=cdt)
    for v in range(n):
        cum[:, v] = np.searchsorted(sorted_db[v].astype(np.float64), edges, side="left")
    occ = 0
    for b0 in range(0, n_buckets, 256):  # in slices: no (B, N) int64 temporary
        part = cum[b0 : min(n_buckets, b0 + 256) + 1].astype(np.int32)
        occ = max(occ, int(np.diff(part, axis=0).max()))
    steps = int(math.ceil(math.log2(occ + 1)))
    return edges, cum, steps


def bucket_range(rmap: RssMap, thresholds) -> tuple[np.ndarray, np.ndarray]:
    """Coarse position range of the first entry >= each threshold, in every row.

    Returns (lo, hi), each (K, N) int64: row v's first entry >= ``thresholds[k]`` lies in
    ``lo[k, v] .. hi[k, v]`` (inclusive).  One bucket look-up, no search.
    """
    t = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    edges = rmap.bucket_edges
    nb = len(edges) - 1
    b = np.searchsorted(edges, t, side="right") - 1  # edges[b] <= t < edges[b+1]
    width = rmap.sorted_db.shape[1]
    cum = rmap.bucket_cum  # (B+1, N)
    bc = np.clip(b, 0, nb - 1)
    lo = cum[bc].astype(np.int64)
    hi = cum[bc + 1].astype(np.int64)
    lo[b < 0] = 0
    hi[b < 0] = 0
    lo[b >= nb] = width
    hi[b >= nb] = width
    return lo, hi


def refine_first_at_or_above(rmap: RssMap, rows, thresholds, lo, hi) -> np.ndarray:
    """Exact position of the first entry >= threshold in each row, given a bracket [lo, hi].

    All arguments are 1-D arrays of one length (``rows`` the row v, ``thresholds`` float64);
    at most ``refine_steps`` binary-search steps over the bracket.
    """
    rows = np.asarray(rows, dtype=np.int64)
    t = np.asarray(thresholds, dtype=np.float64)
    lo = np.array(lo, dtype=np.int64)
    hi = np.array(hi, dtype=np.int64)
    width = rmap.sorted_db.shape[1]
    if width == 0 or lo.size == 0:
        return lo
    flat = rmap.sorted_db.reshape(-1)
    base = rows * width
    for _ in range(rmap.refine_steps):
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) >> 1
        val = flat[base + np.minimum(mid, width - 1)].astype(np.float64)
        right = active & (val < t)
        lo = np.where(right, mid + 1, lo)
        hi = np.where(active & ~right, mid, hi)
    return lo


def first_at_or_above(rmap: RssMap, rows, thresholds) -> np.ndarray:
    """Position of the first entry >= threshold in each of ``rows`` (exact): (R, K) int64.

    ``rows`` (R,) int, ``thresholds`` (K,) float64.  Bucket look-up plus binary search.
    """
    rows = np.asarray(rows, dtype=np.int64)
    t = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    lo, hi = bucket_range(rmap, t)
    lo, hi = lo[:, rows].T, hi[:, rows].T
    tt = np.broadcast_to(t[None, :], lo.shape)
    rr = np.broadcast_to(rows[:, None], lo.shape)
    out = refine_first_at_or_above(rmap, rr.ravel(), tt.ravel(), lo.ravel(), hi.ravel())
    return out.reshape(lo.shape)


# --------------------------------------------------------------------------------------------
# building, caching and ray-tracer files
# --------------------------------------------------------------------------------------------
def cache_key(floorplan: FloorPlan, model: PathLossModel, dtype) -> str:
    """Hex digest of the floor-plan content, the cell size, the model and the storage dtype."""
    h = hashlib.sha256()
    h.update(f"clips-rssmap-v{_FORMAT_VERSION}".encode())
    h.update(repr(floorplan.grid.shape).encode())
    h.update(np.ascontiguousarray(floorplan.grid).tobytes())
    h.update(repr(float(floorplan.cell_m)).encode())
    h.update(json.dumps(asdict(model), sort_keys=True).encode())
    h.update(np.dtype(dtype).name.encode())
    return h.hexdigest()


def build_rssmap(
    floorplan: FloorPlan,
    model: PathLossModel | None = None,
    dtype=np.float32,
    progress: Callable[[str, int, int], None] | None = None,
) -> RssMap:
    """Model map of ``floorplan`` (:func:`model_pathloss_db`) indexed as an :class:`RssMap`.

    ``progress(stage, done, total)`` is called with stage "walls" then "index".
    Peak memory is about the map plus one (N, N) matrix of ``dtype``.
    """
    model = model or PathLossModel()
    dtype = np.dtype(dtype)
    p_walls = (lambda d, t: progress("walls", d, t)) if progress else None
    p_index = (lambda d, t: progress("index", d, t)) if progress else None
    L = model_pathloss_db(floorplan, model, dtype=dtype, progress=p_walls)
    meta = dict(
        source="model",
        model=asdict(model),
        cache_key=cache_key(floorplan, model, dtype),
        floorplan=floorplan.name,
        cell_m=float(floorplan.cell_m),
        grid_shape=list(floorplan.grid.shape),
    )
    rmap = RssMap.from_matrix(L, dtype=dtype, cell_rc=floorplan.accessible_rc, meta=meta, progress=p_index)
    del L
    return rmap


def default_cache_dir() -> Path:
    """``$CLIPS_CACHE_DIR`` or ``$XDG_CACHE_HOME/clips/rssmap`` (``~/.cache/clips/rssmap``)."""
    if os.environ.get("CLIPS_CACHE_DIR"):
        return Path(os.environ["CLIPS_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "clips" / "rssmap"


def map_floorplan_mismatch(meta: dict, cell_rc, floorplan) -> str | None:
    """Why a map of `clips rssmap` (its ``meta`` and ``cell_rc``) is not the map of ``floorplan``, or
    None: another cell size (the same count of cells can come from another cell size and plan), grid,
    or other accessible cells.  A 1 m map read as a 2 m plan's gave median errors of 1.7-8.1 m
    against 0.6-1.3 m, with no word."""
    cell = meta.get("cell_m")
    if cell is not None and abs(float(cell) - float(floorplan.cell_m)) > 1e-9 * max(1.0, float(cell)):
        return (f"the RSS map was built at {float(cell):g} m cells, the floor plan is read at {floorplan.cell_m:g} m; "
                f"build it again at this cell size (clips rssmap FLOORPLAN --cell-m {floorplan.cell_m:g})")
    shape = meta.get("grid_shape")
    if shape is not None and tuple(int(v) for v in shape) != tuple(floorplan.grid.shape):
        return (f"the RSS map's grid is {tuple(int(v) for v in shape)} cells, the floor plan's {tuple(floorplan.grid.shape)}: "
                "it is another floor plan's map; build it from this one (clips rssmap)")
    if cell_rc is not None and not np.array_equal(np.asarray(cell_rc).reshape(-1, 2), floorplan.accessible_rc):
        return "the RSS map's cells are not this floor plan's accessible cells: it is another plan's map; build it from this one (clips rssmap)"
    return None


def cached_rssmap(
    floorplan: FloorPlan,
    model: PathLossModel | None = None,
    dtype=np.float32,
    cache_dir=None,
    progress=None,
) -> RssMap:
    """The model map of ``floorplan``, read from ``cache_dir/<cache key>.npz`` or built and stored there."""
    model = model or PathLossModel()
    key = cache_key(floorplan, model, dtype)
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = path / f"{key}.npz"
    if path.exists():
        try:
            m = RssMap.load(path)
            if m.meta.get("cache_key") == key:
                return m
        except FormatError:
            pass
    m = build_rssmap(floorplan, model, dtype, progress)
    try:
        m.save(path)
    except OSError:
        pass  # a read-only cache is not an error
    return m


def check_pathloss_values(off_db: np.ndarray, L: np.ndarray, path=None, asymmetry_db: float = 1.0) -> None:
    """Refuse a matrix that holds RSS rather than path loss (its median off-diagonal value below
    0 dB: received powers in dBm are negative, path losses m = tx_power − rssi are not); warn of
    negative losses (a gain) and of a matrix that is not symmetric by more than ``asymmetry_db``
    (the engines take L(i, j) = L(j, i), a reciprocal channel)."""
    if off_db.size == 0:
        return
    med = float(np.median(off_db))
    if med < 0:
        raise FormatError(f"the median off-diagonal value is {med:.1f} dB: this looks like RSS in dBm, not path loss; "
                          "save the path loss L = tx_power_dbm - rssi_dbm (positive dB)", path)
    if (off_db < 0).any():
        warn(f"{int((off_db < 0).sum()):,} path losses are negative (down to {float(off_db.min()):.1f} dB, a gain); "
             "they are used as they are", path)
    worst = float(np.max(np.abs(L - L.T))) if L.size else 0.0
    if worst > asymmetry_db:
        warn(f"the path-loss matrix is not symmetric (L(i, j) and L(j, i) differ by up to {worst:.1f} dB); the engines "
             "take the channel as reciprocal: average it with its transpose, (L + L.T) / 2, to say which value you mean", path)


def load_pathloss_file(path, floorplan: FloorPlan | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a ray tracer's path-loss matrix: ``.npy`` (N, N) or ``.npz`` with it and the cell index.

    ``.npz`` arrays: ``pathloss_db`` (or the only array), (N, N) dB; optional ``cell_rc`` (N, 2)
    (row, col) of each index on the floor plan.  With ``floorplan`` the matrix is checked against
    it and, when ``cell_rc`` is given, reordered into the floor plan's cell index.

    Returns
    -------
    L : (N, N) float array in the floor plan's cell order
    cell_rc : (N, 2) int array or None
    """
    path = Path(path)
    if not path.exists():
        raise InputNotFoundError("no such path-loss file", path)
    save_as = "save the (N, N) matrix of dB with numpy.save(FILE.npy, L) or numpy.savez(FILE.npz, pathloss_db=L)"
    magic = {".npy": b"\x93NUMPY", ".npz": b"PK"}.get(path.suffix.lower())
    if magic is not None and not path.is_dir():
        try:
            with open(path, "rb") as fh:
                head = fh.read(len(magic))
        except OSError as e:
            raise FormatError(f"cannot read the path-loss matrix ({e.strerror or e})", path) from None
        if head != magic:  # numpy would call it pickled data and suggest allow_pickle: never for a user's file
            kind = "empty" if not head else f"not a NumPy {path.suffix.lower()} file"
            raise FormatError(f"the file is {kind}; {save_as}", path)
    cell_rc = None
    try:
        if path.suffix.lower() == ".npy":
            L = np.load(path, allow_pickle=False)
        elif path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                if "sorted_db" in z.files:
                    raise FormatError("this is already an RSS map of `clips rssmap`, not a ray tracer's matrix: use it as it "
                                      "is (clips simulate --rssmap, rssmap = in scenario.toml; in Python RssMap.load)", path)
                names = [n for n in z.files if n != "cell_rc"]
                if "pathloss_db" in z.files:
                    L = z["pathloss_db"]
                elif len(names) == 1:
                    L = z[names[0]]
                else:
                    raise FormatError(f"expected an array named 'pathloss_db' in the .npz, found {sorted(z.files)}", path)
                if "cell_rc" in z.files:
                    cell_rc = np.asarray(z["cell_rc"])
        else:
            raise FormatError(f"unknown path-loss file type {path.suffix!r}: expected .npy or .npz", path)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as e:
        if isinstance(e, FormatError):
            raise
        raise FormatError(f"cannot read the path-loss matrix ({e}); {save_as}", path) from None
    if L.ndim != 2 or L.shape[0] != L.shape[1] or L.dtype.kind not in "fiu":
        raise FormatError(f"the path-loss matrix must be a square numeric (N, N) array, got {L.dtype} {L.shape}", path)
    n = L.shape[0]
    off = ~np.eye(n, dtype=bool)
    if not np.isfinite(L[off]).all():
        raise FormatError("the path-loss matrix has non-finite off-diagonal values (NaN/inf); clip unreachable pairs to a large dB value", path)
    check_pathloss_values(L[off], L, path)
    if cell_rc is not None:
        if cell_rc.shape != (n, 2) or cell_rc.dtype.kind not in "iu":
            raise FormatError(f"cell_rc must be an integer ({n}, 2) array of (row, col), got {cell_rc.dtype} {cell_rc.shape}", path)
        cell_rc = cell_rc.astype(np.int64)
    if floorplan is not None:
        if n != floorplan.n_accessible:
            raise FloorplanError(
                f"the path-loss matrix is {n} x {n} but the floor plan has {floorplan.n_accessible} accessible cells; "
                "use the floor plan the ray tracer was run on",
                path,
            )
        if cell_rc is not None:
            r, c = cell_rc[:, 0], cell_rc[:, 1]
            inside = (r >= 0) & (r < floorplan.shape[0]) & (c >= 0) & (c < floorplan.shape[1])
            if not inside.all():
                raise FloorplanError(f"cell_rc[{int(np.flatnonzero(~inside)[0])}] lies outside the floor plan", path)
            target = floorplan.index_grid[r, c]
            if (target < 0).any():
                k = int(np.flatnonzero(target < 0)[0])
                raise FloorplanError(f"cell_rc[{k}] = {tuple(int(x) for x in cell_rc[k])} is not an accessible cell of the floor plan", path)
            if len(np.unique(target)) != n:
                raise FloorplanError("cell_rc names the same cell twice", path)
            order = np.argsort(target)  # file index of each floor-plan index
            L = L[np.ix_(order, order)]
            cell_rc = cell_rc[order]
        else:
            cell_rc = floorplan.accessible_rc.copy()
    return L, cell_rc
