"""Floor-plan files in: the paper's text grid, floor-plan images, ILC GeoJSON maps (I/O edge).

Every loader returns a :class:`clips_fusion.floorplan.FloorPlan` whose geometry follows that
module (row 0 north, x east, y north, origin at the south-west corner of the grid).

* text (``.txt``, ``.grid``): :func:`clips_fusion.floorplan.parse_text_grid` (Fig. 4).
* image (``.png``, ``.jpg``, ...): dark pixels are walls.  The image is cut into cells of
  ``cell_m / pixel_m`` pixels; a cell holding any wall pixel is W -- so a wall one pixel thin
  between two rooms becomes a full wall cell and the rooms stay apart (4-connectivity).  Diagonal
  wall steps are closed so that no 4-connected path and no straight segment slips between two
  diagonal wall cells.  Free cells connected to the image border (or transparent) are outside
  (0); enclosed free space is accessible (1).
* ILC GeoJSON (``.json`` / ``.geojson`` with ``floor_info.json`` beside it): feature 0 is the
  floor outline, the others shops.  Walkable = outline minus shops.  Each cell is sampled at
  ``supersample`` x ``supersample`` points (default 4 x 4); a cell is 1 when at least
  ``min_walkable_fraction`` of them (default: any) are walkable -- so a 1.5 m corridor or a
  doorway narrower than a cell still gives a connected path of cells, and a walk's waypoints
  (which lie on walkable ground) land on accessible cells.  Non-accessible cells touching them are
  W (walls, shop fronts), the rest 0.  Metres:
  ``x = (lon - lon_min) 111319.49 cos(lat_mid)``, ``y = (lat - lat_min) 111319.49`` with the
  outline's bounding box; the grid's origin is one cell south-west of (0, 0) so that the
  boundary walls fit, and waypoints of the ILC files (metres, same frame) fall on the grid.
  Coordinates that cannot be degrees of one floor (beyond +-180 / +-90, or spanning more than
  5 km) are read as metres when that gives 2 m to 5 km, x east and y north (a warning); ``floor_info.json`` is optional, and a
  lone Feature or Polygon is read as the outline.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from pdr.errors import FloorplanError, InputNotFoundError, warn
from pdr.textfile import SAVE_AS, decode_text, detect_encoding, encoding_name, how_found, looks_binary

from .floorplan import ACCESSIBLE, INACCESSIBLE, WALL, FloorPlan, parse_text_grid

TEXT_SUFFIXES = (".txt", ".grid")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff")
GEOJSON_SUFFIXES = (".json", ".geojson")
M_PER_DEG = 111319.49
MAX_FLOOR_SPAN_M = 5000.0  # a GeoJSON outline wider than this is not a floor: its units are wrong
MIN_FLOOR_SPAN_M = 2.0  # ... nor one narrower than this, read as metres
MAX_GRID_CELLS = 25_000_000  # a GeoJSON floor at a cell size that would make a larger grid is refused
#: Sample points per cell side of a GeoJSON map's walkable mask for map matching
#: (:func:`load_walkable_mask`): 1, the cell centre only (measured against 2 and 4 there).
MAP_SUPERSAMPLE = 1


def load_floorplan(path, cell_m: float = 2.0, **options) -> FloorPlan:
    """Dispatch on the file suffix; see the module docstring.  ``options`` go to the loader."""
    path = Path(path)
    if not (isinstance(cell_m, (int, float)) and math.isfinite(cell_m) and cell_m > 0):
        raise ValueError(f"cell_m = {cell_m!r} must be a positive number of metres")
    if not path.exists():
        raise InputNotFoundError("no such floor-plan file", path)
    if path.is_dir():
        raise FloorplanError("is a folder; name the floor-plan file (.txt, .png or geojson_map.json)", path)
    suffix = path.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        fp = load_text_floorplan(path, cell_m, **options)
    elif suffix in IMAGE_SUFFIXES:
        fp = load_image_floorplan(path, cell_m, **options)
    elif suffix in GEOJSON_SUFFIXES:
        fp = load_geojson_floorplan(path, cell_m, **options)
    else:
        raise FloorplanError(
            f"unknown floor-plan type {path.suffix or '(no suffix)'!r}: expected a text grid (.txt, .grid), "
            "an image (.png, .jpg) or an ILC GeoJSON map (.json)",
            path,
        )
    warn_if_disconnected(fp, path)
    return fp


def warn_if_disconnected(fp: FloorPlan, path=None) -> None:
    """A warning when the accessible cells fall apart into areas nobody can walk between (4-neighbours)
    holding at least 5 % of them (a door drawn closed, a wing joined on another floor); stray
    pockets of a cell or two are not worth one."""
    from scipy import ndimage

    lab, n = ndimage.label(fp.grid == ACCESSIBLE)
    if n < 2:
        return
    sizes = np.sort(np.bincount(lab.ravel())[1:])[::-1]
    if fp.n_accessible - sizes[0] >= max(2, 0.05 * fp.n_accessible):
        shown = ", ".join(f"{s:,}" for s in sizes[:3]) + (", ..." if n > 3 else "")
        warn(f"the accessible cells form {n} separate areas ({shown} cells) that nobody can walk between; if they "
             "should connect, a door is drawn closed; if one is outside the building (a courtyard or light well "
             "drawn white), fill it dark or make it transparent in the image", path)


# --------------------------------------------------------------------------------------------
def _grid_text(path: Path) -> str:
    """The text of a text-grid file in UTF-8 or UTF-16 (with a BOM or without: :mod:`pdr.textfile`);
    # comment lines may hold bytes of another encoding (an editor's Latin-1 note), grid lines may not."""
    data = _read_bytes(path)
    codec, bom = detect_encoding(data)
    text = decode_text(data, path, errors="replace")
    what = "expected lines of 1, 0 and W"
    if looks_binary(text):
        raise FloorplanError(f"not a text floor plan (binary content); {what}", path)
    grid_lines = [(k, ln) for k, ln in enumerate(text.splitlines(), start=1) if not ln.strip().startswith("#")]
    bad = next((k for k, ln in grid_lines if "\ufffd" in ln), None)
    if bad is not None:
        raise FloorplanError(f"not {encoding_name(codec)} text{how_found(codec, bom)}: this line has bytes that are not "
                             f"{encoding_name(codec)}; "
                             f"{SAVE_AS}; {what}", path, bad)
    if codec != "utf-8" and any(not ln.isascii() for _, ln in grid_lines):
        # bytes that merely decode as UTF-16 (garbage after FF FE) make CJK characters, not a grid
        raise FloorplanError(f"not a text floor plan: read as {encoding_name(codec)}{how_found(codec, bom)}, its lines "
                             f"are not 1, 0 and W; {SAVE_AS}; {what}", path)
    return text


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as e:
        raise FloorplanError(f"cannot read the file ({e.strerror or e}); check its permissions", path) from None


def load_text_floorplan(path, cell_m: float = 2.0, origin_x_m: float = 0.0, origin_y_m: float = 0.0) -> FloorPlan:
    """The paper's text format (Fig. 4): lines of 1, 0 and W."""
    path = Path(path)
    fp = parse_text_grid(_grid_text(path), cell_m=cell_m, name=path.stem, path=path)
    if origin_x_m or origin_y_m:
        fp = FloorPlan(fp.grid, cell_m, origin_x_m, origin_y_m, fp.name)
    return fp


# --------------------------------------------------------------------------------------------
def close_diagonal_gaps(wall: np.ndarray) -> np.ndarray:
    """Make a boolean wall mask 4-connected: where two wall cells touch only at a corner and
    both other cells of the 2 x 2 block are free, the south-west free one becomes wall too."""
    w = np.array(wall, dtype=bool)
    for _ in range(2):  # a newly added cell can close its own corner; two passes are enough
        a, b = w[:-1, :-1], w[:-1, 1:]
        c, d = w[1:, :-1], w[1:, 1:]
        diag1 = a & d & ~b & ~c  # NW and SE walls
        diag2 = b & c & ~a & ~d  # NE and SW walls
        if not (diag1.any() or diag2.any()):
            break
        w[1:, :-1] |= diag1  # SW cell of the block
        w[1:, 1:] |= diag2  # SE cell of the block
    return w


def _cell_counts(mask: np.ndarray, cell_px: float, n_rows: int, n_cols: int) -> np.ndarray:
    """(n_rows, n_cols) number of True pixels of ``mask`` in each cell of ``cell_px`` pixels, one
    band of pixel rows at a time (no per-pixel index array: a scan of 10^8 pixels stays small)."""
    h, w = mask.shape
    rows = np.minimum((np.arange(h) / cell_px).astype(np.int64), n_rows - 1)
    cols = np.minimum((np.arange(w) / cell_px).astype(np.int64), n_cols - 1)
    edges = np.searchsorted(rows, np.arange(n_rows + 1))
    out = np.zeros((n_rows, n_cols), dtype=np.int64)
    for r in range(n_rows):
        if edges[r + 1] > edges[r]:
            per_col = np.count_nonzero(mask[edges[r] : edges[r + 1]], axis=0)
            out[r] = np.bincount(cols, weights=per_col, minlength=n_cols).astype(np.int64)
    return out


def rasterize_walls(wall_px: np.ndarray, outside_px: np.ndarray | None, cell_px: float) -> np.ndarray:
    """Grid codes from a per-pixel wall mask (True = wall) and an optional outside mask.

    A cell of ``cell_px`` x ``cell_px`` pixels is W if it holds any wall pixel; free cells
    connected (4-neighbours) to the border, or mostly outside pixels, are INACCESSIBLE, the other
    free cells ACCESSIBLE.  Free cells touching the outside mask become W (the building outline).
    """
    from scipy import ndimage

    h, w = wall_px.shape
    n_rows, n_cols = max(1, int(math.ceil(h / cell_px))), max(1, int(math.ceil(w / cell_px)))
    wall = _cell_counts(wall_px, cell_px, n_rows, n_cols) > 0
    wall = close_diagonal_gaps(wall)
    grid = np.where(wall, WALL, ACCESSIBLE).astype(np.uint8)
    if outside_px is not None:  # transparent surroundings: their edge is the building outline
        rows = np.minimum((np.arange(h) / cell_px).astype(np.int64), n_rows - 1)
        cols = np.minimum((np.arange(w) / cell_px).astype(np.int64), n_cols - 1)
        total = np.outer(np.bincount(rows, minlength=n_rows), np.bincount(cols, minlength=n_cols))
        out_count = _cell_counts(outside_px, cell_px, n_rows, n_cols)
        outside = (out_count > 0.5 * total) & ~wall
        edge = ndimage.binary_dilation(outside, structure=np.ones((3, 3), dtype=bool)) & ~outside & ~wall
        grid[edge] = WALL
        grid[outside] = INACCESSIBLE
    free = grid == ACCESSIBLE
    padded = np.pad(grid != WALL, 1, constant_values=True)
    lab, _ = ndimage.label(padded)  # 4-connectivity
    outside_label = lab[0, 0]
    grid[(lab[1:-1, 1:-1] == outside_label) & free] = INACCESSIBLE
    return grid


def _image_masks(im, dark_threshold: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Per-pixel masks of a PIL image: dark (luminance below ``dark_threshold``, 0 black .. 1
    white, transparent pixels composited onto white) and transparent (None when no pixel is).

    16-bit and 32-bit grey images are scaled by their range (PIL's own conversion to 8 bits clips
    them: a 16-bit dark grey would become white); the other modes go through PIL at one byte per
    pixel, so a large scan costs a few bytes per pixel."""
    from PIL import Image

    if im.mode.startswith("I") or im.mode == "F":  # I;16*, I (32-bit), F (float): one grey channel
        a = np.asarray(im, dtype=np.float32)
        top = float(np.nanmax(a)) if a.size else 1.0
        if im.mode.startswith("I;16"):
            full = 65535.0
        else:
            full = next((v for v in (1.0, 255.0, 65535.0) if top <= v), max(top, 1.0))
        return a < dark_threshold * full, None  # NaN is not dark
    if "A" not in im.getbands() and "transparency" not in im.info:
        return np.asarray(im.convert("L")) < dark_threshold * 255.0, None
    rgba = im.convert("RGBA")
    outside = np.asarray(rgba.getchannel("A")) < 128
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
    dark = np.asarray(Image.alpha_composite(white, rgba).convert("L")) < dark_threshold * 255.0
    return dark, (outside if outside.any() else None)


def load_image_floorplan(
    path,
    cell_m: float = 2.0,
    pixel_m: float | None = None,
    width_m: float | None = None,
    dark_threshold: float = 0.5,
) -> FloorPlan:
    """A floor-plan image where dark lines are walls.

    Parameters
    ----------
    pixel_m : float, optional
        Metres per pixel.  Or give ``width_m``, the width of the whole image in metres.
        Neither: a cell is 10 pixels (a warning).
    dark_threshold : float
        Luminance (0 black .. 1 white, transparent = white) below which a pixel is a wall.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not 0 < dark_threshold < 1:
        raise ValueError(f"dark_threshold = {dark_threshold!r} must be between 0 and 1 (exclusive)")
    try:
        with warnings.catch_warnings(record=True) as bombs:  # PIL's "could be decompression bomb DOS attack"
            warnings.simplefilter("always", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                im.load()
                wall_px, outside_px = _image_masks(im, dark_threshold)
        if any(issubclass(b.category, Image.DecompressionBombWarning) for b in bombs):
            mpx = wall_px.size / 1e6
            warn(f"the image is {mpx:.0f} Mpx, large for a floor plan (reading it takes ~{mpx * 5 / 1000:.1f} GB); "
                 "downscale it (and give the matching --pixel-m / --width-m) to save time and memory", path)
    except Image.DecompressionBombError:
        raise FloorplanError(
            f"the image is too large to read safely (more than {2 * (Image.MAX_IMAGE_PIXELS or 0):,} pixels); "
            "downscale it (and give the matching --pixel-m / --width-m)", path) from None
    except MemoryError:
        raise FloorplanError("the image is too large for this computer's memory; downscale it (and give the matching "
                             "--pixel-m / --width-m)", path) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise FloorplanError(f"cannot read the image ({e}); expected a PNG/JPEG floor plan", path) from None
    h, w = wall_px.shape
    if pixel_m is not None and width_m is not None and not abs(pixel_m * w - width_m) <= 0.01 * width_m:
        raise FloorplanError(
            f"the scale is given twice and the two disagree: the image is {w} pixels wide, so {pixel_m:g} m per pixel "
            f"makes it {pixel_m * w:g} m, not {width_m:g} m; give only --pixel-m or --width-m (scenario.toml: pixel_m "
            "or width_m)", path)
    if pixel_m is None and width_m is None:
        cell_px = 10.0
        warn(f"no scale given: assuming a {cell_m:g} m cell is 10 pixels; give the scale with --pixel-m or "
             "--width-m (scenario.toml: pixel_m or width_m)", path)
    else:
        if pixel_m is None:
            if not (width_m and math.isfinite(width_m) and width_m > 0):
                raise ValueError(f"width_m = {width_m!r} must be a positive number of metres")
            pixel_m = width_m / w
        if not (math.isfinite(pixel_m) and pixel_m > 0):
            raise ValueError(f"pixel_m = {pixel_m!r} must be a positive number of metres per pixel")
        cell_px = cell_m / pixel_m
    if cell_px < 1:
        raise FloorplanError(f"a {cell_m:g} m cell is {cell_px:.2f} pixels: the image is too coarse for that cell size", path)
    if outside_px is not None and np.count_nonzero(~wall_px & ~outside_px) < np.count_nonzero(wall_px):
        outside_px = None  # dark lines on a transparent canvas: the transparency is the paper, not the outside
    grid = rasterize_walls(wall_px, outside_px, cell_px)
    if outside_px is None and np.count_nonzero(wall_px) > 0.5 * wall_px.size:
        # mostly dark: light lines on a dark background (an inverted plan, a blueprint) read the
        # other way round give more floor; dark surroundings around a light building do not
        inverted = rasterize_walls(~wall_px, None, cell_px)
        n_dark, n_light = int((grid == ACCESSIBLE).sum()), int((inverted == ACCESSIBLE).sum())
        if n_light > n_dark:
            warn(f"the image is mostly dark: read as light walls on a dark background ({n_light} accessible cells; "
                 f"dark walls would give {n_dark}); invert the image if its walls are the dark lines", path)
            grid = inverted
    if not (grid == ACCESSIBLE).any():
        why = ("no pixel is dark enough to be a wall (walls are read below half-grey): draw the walls darker"
               if not wall_px.any() else
               "walls must be dark lines on a light background and the building closed (a gap in the outer wall lets "
               "the outside in); check the scale too")
        raise FloorplanError(f"no enclosed free space found: {why}", path)
    return FloorPlan(grid, cell_m=cell_m, name=path.stem)


# --------------------------------------------------------------------------------------------
def _rings(geometry) -> list[list[np.ndarray]]:
    """Polygons of a GeoJSON geometry as lists of rings (exterior first), (P, 2) lon/lat arrays."""
    if not isinstance(geometry, dict):
        raise ValueError("it has no geometry")
    kind = geometry.get("type")
    coords = geometry.get("coordinates")
    if kind == "Polygon":
        polys = [coords]
    elif kind == "MultiPolygon":
        polys = coords
    else:
        raise ValueError(f"geometry type {kind!r} is not a Polygon or MultiPolygon")
    if not isinstance(polys, list) or not all(isinstance(p, list) for p in polys):
        raise ValueError("its coordinates are not a list of rings")
    if not polys:
        raise ValueError(f"its coordinates are empty (a {kind} with no polygon)")
    out = []
    for poly in polys:
        try:
            rings = [np.asarray(r, dtype=float) for r in poly]
        except (TypeError, ValueError):
            raise ValueError("a ring's points must be [x, y] pairs of numbers") from None
        if not rings or any(r.ndim != 2 or r.shape[1] < 2 or len(r) < 3 for r in rings):
            raise ValueError("a polygon ring has fewer than 3 [x, y] points")
        rings = [r[:, :2] for r in rings]
        if not all(np.isfinite(r).all() for r in rings):
            raise ValueError("a ring has a coordinate that is not a finite number (NaN or infinity)")
        out.append(rings)
    return out


def _inside(rings_xy: list[list[np.ndarray]], pts: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test of points (P, 2) against polygons with holes.

    Each polygon tests only the points inside its exterior ring's bounding box (a shop covers a
    few per cent of the floor: ILC site2/F4 at 0.5 m cells: 26 s before, 5 s);
    :func:`_inside_reference` tests every point against every polygon."""
    from matplotlib.path import Path as MplPath

    inside = np.zeros(len(pts), dtype=bool)
    x, y = pts[:, 0], pts[:, 1]
    for rings in rings_xy:
        (x0, y0), (x1, y1) = rings[0].min(axis=0), rings[0].max(axis=0)
        sel = np.flatnonzero((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
        if not sel.size:
            continue
        p = pts[sel]
        poly_in = MplPath(rings[0]).contains_points(p)
        for hole in rings[1:]:
            poly_in &= ~MplPath(hole).contains_points(p)
        inside[sel] |= poly_in
    return inside


def _inside_reference(rings_xy: list[list[np.ndarray]], pts: np.ndarray) -> np.ndarray:
    """Plain reference of :func:`_inside`: every point against every polygon."""
    from matplotlib.path import Path as MplPath

    inside = np.zeros(len(pts), dtype=bool)
    for rings in rings_xy:
        poly_in = MplPath(rings[0]).contains_points(pts)
        for hole in rings[1:]:
            poly_in &= ~MplPath(hole).contains_points(pts)
        inside |= poly_in
    return inside


def load_geojson_floorplan(path, cell_m: float = 2.0, floor_info=None, *, supersample: int = 4,
                           min_walkable_fraction: float | None = None) -> FloorPlan:
    """ILC GeoJSON map (feature 0 the outline, the others shops) + ``floor_info.json`` beside it.

    Parameters
    ----------
    floor_info : path, optional
        The ``floor_info.json`` (default: beside ``path``).  Its ``map_info`` width/height (m) is
        checked against the outline's size (a warning when they differ by more than 1 %).
    supersample : int
        Each cell is tested at ``supersample x supersample`` points on a regular sub-grid (cell
        centres of the sub-cells), 1 to 16; 1 = the cell centre only.
    min_walkable_fraction : float, optional
        A cell is accessible when the walkable fraction of its sample points is at least this, in
        (0, 1]; default (None): any walkable point makes it accessible.

    Notes
    -----
    With only the centre tested, a cell whose centre falls on a shop is inaccessible although a
    person walks through most of it; a walk's waypoint polyline then crosses inaccessible cells
    and dead reckoning eliminates the true candidate.  Supersampling keeps every cell that holds
    walkable ground.
    """
    path = Path(path)
    if not (isinstance(supersample, (int, np.integer)) and 1 <= supersample <= 16):
        raise ValueError(f"supersample = {supersample!r} must be an integer in [1, 16]")
    if min_walkable_fraction is not None and not (0.0 < min_walkable_fraction <= 1.0):
        raise ValueError(f"min_walkable_fraction = {min_walkable_fraction!r} must be in (0, 1]")
    # UTF-8 or UTF-16, a BOM (Windows editors) or none: pdr.textfile
    text = decode_text(_read_bytes(path), path, error=FloorplanError, what="expected an ILC geojson_map.json")
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as e:  # (JSONDecodeError, or an integer of over 4,300 digits)
        line = getattr(e, "lineno", None)
        raise FloorplanError(f"not valid JSON ({getattr(e, 'msg', e)}); expected an ILC geojson_map.json", path, line) from None
    if isinstance(doc, dict) and doc.get("type") == "Feature":  # one Feature: the outline alone
        doc = {"features": [doc]}
    elif isinstance(doc, dict) and doc.get("type") in ("Polygon", "MultiPolygon"):  # a bare geometry
        doc = {"features": [{"geometry": doc}]}
    feats = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(feats, list) or not feats:
        raise FloorplanError("no 'features' in the GeoJSON: expected the floor outline then the shops", path)
    try:
        outline = _rings(feats[0].get("geometry") if isinstance(feats[0], dict) else None)
    except ValueError as e:
        raise FloorplanError(f"feature 0 (the floor outline) is not a polygon: {e}", path) from None
    shops, skipped = [], []
    for k, f in enumerate(feats[1:], start=1):
        try:
            shops.extend(_rings(f.get("geometry") if isinstance(f, dict) else None))
        except ValueError as e:
            skipped.append(f"feature {k}: {e}")
    if skipped:
        warn(f"{len(skipped)} feature(s) skipped, not polygons (first: {skipped[0]})", path)
    allpts = np.concatenate([r for rings in outline for r in rings])
    lon_min, lat_min = allpts.min(axis=0)
    lon_max, lat_max = allpts.max(axis=0)
    lat_mid = 0.5 * (lat_min + lat_max)
    kx = M_PER_DEG * math.cos(math.radians(min(abs(lat_mid), 89.0)))
    with np.errstate(over="ignore"):  # absurd coordinates give an infinite span, refused below
        deg_span_m = ((lon_max - lon_min) * kx, (lat_max - lat_min) * M_PER_DEG)
        metre_span_m = (lon_max - lon_min, lat_max - lat_min)
    lonlat = bool((np.abs(allpts[:, 0]) <= 180).all() and (np.abs(allpts[:, 1]) <= 90).all())
    if lonlat and max(deg_span_m) <= MAX_FLOOR_SPAN_M:
        def to_m(r):
            return np.column_stack([(r[:, 0] - lon_min) * kx, (r[:, 1] - lat_min) * M_PER_DEG])
    elif MIN_FLOOR_SPAN_M <= max(metre_span_m) <= MAX_FLOOR_SPAN_M:  # projected or local coordinates, in metres
        warn(f"the coordinates are not longitude/latitude degrees of a floor (x {lon_min:.6g} .. {lon_max:.6g}, "
             f"y {lat_min:.6g} .. {lat_max:.6g}): read as metres, x east and y north", path)
        kx = None

        def to_m(r):
            return np.column_stack([r[:, 0] - lon_min, r[:, 1] - lat_min])
    else:
        as_deg = f"{deg_span_m[0] / 1000:,.1f} x {deg_span_m[1] / 1000:,.1f} km read as degrees, " if lonlat else ""
        raise FloorplanError(
            f"the floor outline spans {as_deg}{metre_span_m[0]:,.6g} x {metre_span_m[1]:,.6g} m read as metres: "
            f"not the size of a floor ({MIN_FLOOR_SPAN_M:g} m to {MAX_FLOOR_SPAN_M / 1000:g} km); give the "
            "coordinates as longitude/latitude degrees (WGS 84, as ILC) or in metres", path)

    outline_m = [[to_m(r) for r in rings] for rings in outline]
    shops_m = [[to_m(r) for r in rings] for rings in shops]
    width_m, height_m = (deg_span_m if kx is not None else metre_span_m)
    info_path = Path(floor_info) if floor_info is not None else path.with_name("floor_info.json")
    if info_path.is_file():
        text = decode_text(_read_bytes(info_path), info_path, error=FloorplanError, what="expected an ILC floor_info.json")
        expected = 'expected {"map_info": {"height": H, "width": W}} in metres, as ILC writes it'
        try:
            info = json.loads(text)
        except (ValueError, RecursionError) as e:  # (JSONDecodeError, or an integer of over 4,300 digits)
            raise FloorplanError(f"not valid JSON ({getattr(e, 'msg', e)}); {expected}", info_path,
                                 getattr(e, "lineno", None)) from None
        info = info.get("map_info") if isinstance(info, dict) else None
        if not isinstance(info, dict):
            raise FloorplanError(f"no map_info object in the file; {expected}", info_path)
        try:
            w_info, h_info = float(info["width"]), float(info["height"])
        except KeyError as e:
            raise FloorplanError(f"map_info has no {e} key; {expected}", info_path) from None
        except (ValueError, TypeError):
            raise FloorplanError(f"map_info width = {info['width']!r}, height = {info['height']!r}: not numbers; {expected}",
                                 info_path) from None
        if not all(math.isfinite(v) and 0 < v <= MAX_FLOOR_SPAN_M for v in (w_info, h_info)):
            warn(f"map_info width = {w_info:g}, height = {h_info:g} ignored: not a floor's size in metres (0 to "
                 f"{MAX_FLOOR_SPAN_M:g}); the outline's {width_m:.1f} x {height_m:.1f} m is used", info_path)
        else:
            if abs(w_info - width_m) > 0.01 * w_info or abs(h_info - height_m) > 0.01 * h_info:
                warn(
                    f"floor_info says {w_info:.1f} x {h_info:.1f} m but the outline spans {width_m:.1f} x {height_m:.1f} m",
                    info_path,
                )
            width_m, height_m = max(width_m, w_info), max(height_m, h_info)
    elif info_path.exists():
        raise FloorplanError("is a folder, not the floor_info.json file", info_path)
    elif floor_info is not None:
        raise InputNotFoundError("no such floor_info.json", info_path)
    # one cell of margin on every side for the boundary walls
    n_cols = int(math.ceil(width_m / cell_m)) + 2
    n_rows = int(math.ceil(height_m / cell_m)) + 2
    if n_rows * n_cols > MAX_GRID_CELLS:
        raise FloorplanError(f"a {width_m:,.0f} x {height_m:,.0f} m floor at {cell_m:g} m cells is {n_rows:,} x {n_cols:,} "
                             f"cells, more than {MAX_GRID_CELLS:,}; choose a larger cell_m", path)
    ox, oy = -cell_m, -cell_m
    k = int(supersample)
    sub = (np.arange(k) + 0.5) / k  # sub-point positions inside a cell, cell units
    frac = np.zeros((n_rows, n_cols))
    band = max(1, 250_000 // (n_cols * k * k))  # rows per pass: memory stays bounded on a large floor
    for r0 in range(0, n_rows, band):
        rr, cc = np.mgrid[r0 : min(r0 + band, n_rows), 0:n_cols]
        cx = ox + (cc[..., None, None] + sub[None, None, None, :]) * cell_m
        cy = oy + (n_rows - rr[..., None, None] - sub[None, None, :, None]) * cell_m
        cx, cy = np.broadcast_arrays(cx, cy)
        pts = np.column_stack([cx.ravel(), cy.ravel()])
        inside = _inside(outline_m, pts)
        if shops_m:
            inside &= ~_inside(shops_m, pts)
        frac[r0 : r0 + rr.shape[0]] = inside.reshape(rr.shape[0], n_cols, k * k).mean(axis=2)
    walk = frac >= min_walkable_fraction - 1e-12 if min_walkable_fraction is not None else frac > 0
    if not walk.any():
        raise FloorplanError(f"no walkable cell at {cell_m:g} m: the outline minus the shops is empty or too thin", path)
    from scipy import ndimage

    near = ndimage.binary_dilation(walk, structure=np.ones((3, 3), dtype=bool))
    grid = np.full((n_rows, n_cols), INACCESSIBLE, dtype=np.uint8)
    grid[near & ~walk] = WALL
    grid[walk] = ACCESSIBLE
    return FloorPlan(grid, cell_m=cell_m, origin_x_m=ox, origin_y_m=oy, name=path.parent.name or path.stem)


# ----------------------------------------------------------------------------- map matching


def walkable_mask(fp: FloorPlan):
    """The walkable mask (:class:`pdr.map_matching.WalkableMask`) of a floor plan: its accessible cells."""
    from pdr.map_matching import WalkableMask

    return WalkableMask(fp.grid == ACCESSIBLE, fp.cell_m, fp.origin_x_m, fp.origin_y_m)


def load_walkable_mask(path, map_cell_m: float | None = None, *, pixel_m: float | None = None,
                       width_m: float | None = None, supersample: int = MAP_SUPERSAMPLE):
    """Any floor plan :func:`load_floorplan` reads, as a walkable mask for map-aided dead reckoning.

    The one place where the mask of :func:`pdr.map_matching.map_match` is built from a file
    (``clips pdr --floorplan``, ``clips locate``'s map-matched entry, ``bench_pdr_ilc.py``).

    Parameters
    ----------
    path : str or Path
        A text grid, an image or an ILC GeoJSON map (see :func:`load_floorplan`).
    map_cell_m : float, optional
        Cell size, metres, in [0.05, 10].  Default: 0.5 m for GeoJSON and images; a text grid is
        read at its own cell size (default 2 m).
    pixel_m, width_m : float, optional
        An image's scale (see :func:`load_image_floorplan`); ignored for the other kinds.
    supersample : int
        GeoJSON only: each cell is tested at ``supersample x supersample`` points and is walkable
        when **any** of them is walkable ground (:func:`load_geojson_floorplan`), 1 to 16;
        default :data:`MAP_SUPERSAMPLE` (1: the cell centre only).

    Returns
    -------
    pdr.map_matching.WalkableMask

    Raises
    ------
    ValueError
        ``map_cell_m`` outside [0.05, 10] m or ``supersample`` not an integer in [1, 16].

    Notes
    -----
    With the centre only, a cell whose centre lies on a shop is shut although part of it is
    floor, so a passage narrower than about two cells can close; with ``supersample > 1`` every
    cell holding some floor is open, which widens each corridor by up to a cell.  Measured on ILC
    2.0 site2/F4 (26 walks, 0.5 m cells), the waypoint polylines enter non-walkable cells 13 times
    (9.1 m of 1,101 m) with 1, 6 times (5.2 m) with 2 and 4 times (4.2 m) with 4 x 4 points; they
    cross the GeoJSON's shops themselves on 6 segments (7.9 m: waypoints cut corners).  Yet the
    map-matched heading error (``bench_pdr_ilc.py``, leave-one-out, ensemble seeds 0-2) is
    7.0 / 6.6 / 6.5 deg with 1, 7.2 / 7.2 / 7.1 deg with 2 and 7.1 / 7.6 / 7.6 deg with 4 points
    (seeds 0-5: mean 7.03 deg with 1, 7.38 deg with 4): the wider corridors say less about the
    heading, so the centre test stays the default.
    """
    if map_cell_m is not None and not (math.isfinite(map_cell_m) and 0.05 <= map_cell_m <= 10):
        raise ValueError(f"map_cell_m = {map_cell_m!r} must be between 0.05 and 10 m")
    if isinstance(supersample, bool) or not (isinstance(supersample, (int, np.integer)) and 1 <= supersample <= 16):
        raise ValueError(f"supersample = {supersample!r} must be an integer in [1, 16]")
    suffix = Path(path).suffix.lower()
    if suffix in TEXT_SUFFIXES:
        fp = load_floorplan(path, cell_m=2.0 if map_cell_m is None else map_cell_m)
    elif suffix in GEOJSON_SUFFIXES:
        fp = load_floorplan(path, cell_m=0.5 if map_cell_m is None else map_cell_m, supersample=int(supersample))
    elif suffix in IMAGE_SUFFIXES:
        fp = load_floorplan(path, cell_m=0.5 if map_cell_m is None else map_cell_m, pixel_m=pixel_m, width_m=width_m)
    else:
        fp = load_floorplan(path, cell_m=0.5 if map_cell_m is None else map_cell_m)
    return walkable_mask(fp)
