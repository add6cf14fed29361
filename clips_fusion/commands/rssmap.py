"""Build the RSS map of a floor plan: the path loss between every pair of accessible cells.

The map is the paper's M x (N-1) matrix L[u, v] (Section IV-A), indexed for fast matching (every
column sorted once) and written as an .npz that `clips locate` / `clips simulate` and
clips_fusion.rssmap.RssMap.load read.

Input: a floor plan -- the paper's text grid (.txt/.grid: 1 accessible, 0 inaccessible, W wall),
an image (.png/.jpg, dark lines are walls; give --pixel-m or --width-m) or an ILC GeoJSON map
(geojson_map.json with floor_info.json beside it).  The path loss comes from the ITU-R P.1238
model at 2.4 GHz, L = 39.6 + 30 log10(d) dB (d >= 1 m), plus --wall-db for each wall crossed on
the straight line between cell centres; or, with --matrix, from a ray tracer's (N, N) matrix
(.npy, or .npz with 'pathloss_db' and optionally 'cell_rc', the (row, col) of every index).

Output: MAP.npz.  It is a cache: when MAP.npz already holds the map of the same floor plan,
cell size and parameters, nothing is rebuilt (use --force to rebuild).  Progress goes to stderr.
With --png PICTURE.png, also a picture to check the plan was read right: its walls, accessible
and inaccessible cells, and the path loss from one cell (--png-from X,Y in metres; default the
accessible cell nearest the plan's centre) to every other.

Memory: N (N-1) values (4 bytes with float32, 2 with float16) plus N^2 2-byte ranks; 10,000
accessible cells take about 0.6 GB (float32) or 0.4 GB (float16).

Examples:
  clips rssmap floor.txt --out floor_map.npz
  clips rssmap geojson_map.json --cell-m 2 --wall-db 5 --dtype float16 --out site2_F4.npz
  clips rssmap floor.png --width-m 60 --matrix raytraced.npz --out floor_map.npz
  clips rssmap floor.png --width-m 60 --out floor_map.npz --png floor_map.png --png-from 12,30
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from pdr.errors import ClipsError, FloorplanError, FormatError, InputNotFoundError, warn

from . import check_output_file

HELP = "build (or reuse) the RSS path-loss map of a floor plan"


def add_arguments(parser) -> None:
    parser.add_argument("floorplan", metavar="FLOORPLAN", help="floor plan: .txt/.grid, .png/.jpg or geojson_map.json")
    parser.add_argument("--out", required=True, metavar="MAP.npz", help="output map file (.npz)")
    parser.add_argument("--cell-m", type=float, default=2.0, help="grid cell size in metres (default 2)")
    parser.add_argument("--pixel-m", type=float, default=None, help="images: metres per pixel")
    parser.add_argument("--width-m", type=float, default=None, help="images: width of the image in metres")
    parser.add_argument("--pl0-db", type=float, default=39.6, help="path loss at 1 m, dB (default 39.6, 2.4 GHz)")
    parser.add_argument("--exponent-db", type=float, default=30.0, help="dB per decade of distance (default 30)")
    parser.add_argument("--min-distance-m", type=float, default=1.0, help="distances below are clamped (default 1 m)")
    parser.add_argument("--wall-db", type=float, default=4.0, help="loss per wall crossed, dB (default 4)")
    parser.add_argument("--max-walls", type=int, default=None, help="count at most this many walls (default: all)")
    parser.add_argument(
        "--dtype", choices=("float16", "float32", "float64"), default="float32",
        help="storage of the dB values (default float32; float16 halves the values' memory)",
    )
    parser.add_argument("--matrix", metavar="FILE", default=None, help="use a ray tracer's matrix (.npy/.npz) instead of the model")
    parser.add_argument("--png", metavar="PICTURE.png", default=None,
                        help="also draw the plan as read and the path loss from one cell (a check of the plan)")
    parser.add_argument("--png-from", metavar="X,Y", default=None,
                        help="--png: the cell the path loss is drawn from, metres (default: nearest the centre)")
    parser.add_argument("--force", action="store_true", help="rebuild even when --out is up to date")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


class _Progress:
    """A one-line progress bar on stderr (a terminal); into a file or pipe, a line per quarter of each stage."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr is not None
        self.last = 0.0
        self.tty = bool(self.enabled and getattr(sys.stderr, "isatty", lambda: False)())
        self.quarters: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        if not self.tty:  # a log: no carriage returns
            q = min(4, int(4 * done / max(total, 1)))
            if q > self.quarters.get(stage, -1):
                self.quarters[stage] = q
                sys.stderr.write(f"{stage:>6} {25 * q:3d}%\n")
                sys.stderr.flush()
            return
        now = time.monotonic()
        if done < total and now - self.last < 0.2:
            return
        self.last = now
        frac = done / max(total, 1)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{stage:>6} [{bar:<30}] {100 * frac:5.1f}%")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run(args) -> int:
    from clips_fusion import rssmap as rm
    from clips_fusion.floorplan import load_floorplan
    from clips_fusion.floorplan_files import IMAGE_SUFFIXES

    out = check_output_file(args.out, example="map.npz")
    png = None if args.png is None else check_output_file(args.png, option="--png", example="map.png")
    if png is not None and png.suffix.lower() != ".png":
        raise ClipsError(f"--png {args.png}: the picture is a PNG; name it {png.with_suffix('.png').name}")
    if png is not None and png.resolve() == Path(args.floorplan).resolve():
        raise FormatError("--png is the FLOORPLAN file itself; choose another file for the picture", png)
    if png is not None and png.resolve() == out.resolve():
        raise ClipsError(f"--png {args.png} is the --out file: the picture would replace the map; give the map a "
                         f"name of its own, e.g. {out.with_suffix('.npz').name}")
    png_from = None if args.png_from is None else _parse_xy(args.png_from, "--png-from")
    if png_from is not None and png is None:
        raise ClipsError("--png-from needs --png PICTURE.png (where to draw the path loss from it)")
    if out.suffix.lower() == ".npy":  # an .npz under a matrix's name: clips locate would read it as a .npy matrix
        raise ClipsError(f"--out {args.out}: the RSS map is an .npz archive, not a .npy matrix; name it "
                         f"{out.with_suffix('.npz').name}")
    for option, given in (("FLOORPLAN", args.floorplan), ("--matrix", args.matrix)):
        if given is not None and out.exists() and Path(given).exists() and out.resolve() == Path(given).resolve():
            raise FormatError(f"--out is the {option} file itself; choose another file for the map", out)
    if args.matrix is not None:
        mpath = Path(args.matrix)
        if not mpath.exists():
            raise InputNotFoundError("no such path-loss matrix file; give the ray tracer's .npy/.npz", mpath)
        if mpath.is_dir():
            raise FormatError("is a folder; give the ray tracer's .npy/.npz matrix file", mpath)
    options = {}
    src = Path(args.floorplan)
    if src.suffix.lower() in IMAGE_SUFFIXES:
        options = dict(pixel_m=args.pixel_m, width_m=args.width_m)
    try:
        fp = load_floorplan(src, cell_m=args.cell_m, **options)
    except ClipsError:
        raise
    except ValueError as e:  # a bad option value (cell size, scale)
        raise FloorplanError(f"{e}", src) from None
    try:
        model = rm.PathLossModel(
            pl0_db=args.pl0_db,
            exponent_db=args.exponent_db,
            min_distance_m=args.min_distance_m,
            wall_loss_db=args.wall_db,
            max_walls=args.max_walls,
        )
    except ValueError as e:
        raise FormatError(f"bad model parameter: {e}") from None
    dtype = np.dtype(args.dtype)
    or_float16 = ", or --dtype float16" if dtype.itemsize > 2 else ""
    why = rm.map_memory_problem(fp.n_accessible, dtype)
    if why:
        raise FloorplanError(f"at --cell-m {args.cell_m:g}, {why}; give a larger --cell-m (the map shrinks with the "
                             f"fourth power of the cell size){or_float16}", src)
    key = rm.cache_key(fp, model, dtype)
    if args.matrix:
        key = hashlib.sha256((key + _file_digest(Path(args.matrix))).encode()).hexdigest()
    if out.exists() and not args.force:
        try:
            old = rm.RssMap.load(out)
        except FormatError:
            # not an RSS map: a file the user had, never replaced without being asked
            raise FormatError("already exists and is not an RSS map; pass --force to replace it or choose another --out",
                              out) from None
        if old is not None and old.meta.get("cache_key") == key:
            print(f"{out}: up to date ({old.n} cells, {old.nbytes / 1e6:.1f} MB); --force rebuilds it")
            if png is not None:
                _picture(png, fp, old, png_from)
            return 0
    progress = _Progress(not args.quiet)
    t0 = time.perf_counter()
    try:
        rmap = _build(args, rm, fp, model, dtype, key, progress)
    except ClipsError:  # already says which file and what to do
        raise
    except ValueError as e:  # path losses the storage cannot hold (a model or matrix far off any floor)
        raise FormatError(f"{e}", args.matrix or src) from None
    except MemoryError:  # the map fits, its build's (N, N) temporaries did not
        raise FloorplanError(
            f"out of memory building the RSS map of its {fp.n_accessible:,} accessible cells (the map alone takes "
            f"{rm.map_nbytes(fp.n_accessible, dtype) / 1e9:,.1f} GB); give a larger --cell-m{or_float16}", src) from None
    rmap.save(out)
    dt = time.perf_counter() - t0
    print(
        f"{out}: {rmap.n} accessible cells, {rmap.dtype.name} dB, {rmap.nbytes / 1e6:.1f} MB in memory, "
        f"built in {dt:.1f} s ({'ray-tracer matrix ' + str(args.matrix) if args.matrix else 'P.1238 + %g dB/wall' % model.wall_loss_db})"
    )
    if png is not None:
        _picture(png, fp, rmap, png_from)
    return 0


def _parse_xy(text: str, option: str) -> tuple[float, float]:
    parts = text.replace(";", ",").split(",")
    try:
        x, y = (float(v) for v in parts)
    except ValueError:
        raise ClipsError(f"{option} {text!r}: give two numbers in metres, x east and y north, e.g. {option} 12.5,30") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise ClipsError(f"{option} {text!r}: give finite coordinates in metres")
    return x, y


def _picture(png: Path, fp, rmap, from_xy) -> None:
    """The plan as read, with the path loss from one accessible cell to every other (an atomic PNG)."""
    from clips_fusion.plots_floor import floorplan_figure

    cells = fp.cell_xy_m
    if rmap.n != cells.shape[0]:
        raise FormatError(f"the map has {rmap.n} cells and the plan {cells.shape[0]}; rebuild it with --force", png)
    target = np.mean(cells, axis=0) if from_xy is None else np.asarray(from_xy, float)
    v = int(np.argmin(np.hypot(*(cells - target).T)))
    far = float(np.hypot(*(cells[v] - target)))
    if from_xy is not None and far > 2 * fp.cell_m:
        warn(f"--png-from {from_xy[0]:g},{from_xy[1]:g} is {far:.1f} m from the nearest accessible cell; "
             f"drawing from ({cells[v, 0]:.1f}, {cells[v, 1]:.1f}) m")
    floorplan_figure(fp, png, title=f"{fp.name or png.stem}: {fp.n_accessible:,} accessible cells of {fp.cell_m:g} m "
                                    "(coloured: accessible, grey: inaccessible, dark: walls)",
                     cell_values=rmap.column(v), truth_xy_m=cells[v], cmap="viridis_r",
                     value_label=f"path loss (dB) from the star at ({cells[v, 0]:.1f}, {cells[v, 1]:.1f}) m")
    print(f"{png}: the floor plan as read, path loss from ({cells[v, 0]:.1f}, {cells[v, 1]:.1f}) m")


def _build(args, rm, fp, model, dtype, key, progress):
    """The map of `run`: from the --matrix file, else from the model."""
    if args.matrix:
        L, cell_rc = rm.load_pathloss_file(args.matrix, fp)
        meta = dict(source="file", matrix=str(args.matrix), cache_key=key, floorplan=fp.name,
                    cell_m=float(fp.cell_m), grid_shape=list(fp.shape))
        rmap = rm.RssMap.from_matrix(L, dtype=dtype, cell_rc=cell_rc, meta=meta,
                                     progress=lambda d, t: progress("index", d, t))
        del L
    else:
        rmap = rm.build_rssmap(fp, model, dtype=dtype, progress=progress)
        rmap.meta["model"] = asdict(model)
    return rmap
