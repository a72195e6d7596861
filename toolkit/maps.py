"""Occupancy grids in the ROS map_server format, as obstacles.

A map is a YAML file (``image``, ``resolution``, ``origin``, ``occupied_thresh``,
``free_thresh``, ``negate``, optional ``mode``) and a PGM/PNG image, the image path
resolved relative to the YAML file. Pixels are read as in map_server's trinary mode:
``p = (255 - value) / 255`` (``p = value / 255`` when ``negate``), occupied when
``p > occupied_thresh``, free when ``p < free_thresh``, unknown otherwise; colour
pixels are the mean of their R, G, B channels, alpha is ignored. Occupied *and*
unknown cells are obstacles (an unmapped cell is not known to be free). ``mode``
``trinary`` and ``scale`` give the same obstacles (scale differs only in the cost of
the in-between cells); ``raw`` is refused. A non-zero origin yaw is refused (the
bounds box would no longer match the image).

The image's top row is the largest y; ``origin`` is the lower-left corner of the
lower-left pixel, in m. The obstacle region is the exact union of the obstacle cells:
:func:`grid_edges` gives its boundary (cell edges between obstacle and free cells,
merged along rows and columns) as a :class:`toolkit.polygons.PolygonSet` with one
owner, which is what certification and the exact planner use; :func:`grid_polygons`
gives the same region as merged :class:`~toolkit.polygons.Polygon` objects (with
holes), computed in integer cell coordinates so the union is exact.

Needs the ``maps`` extra (Pillow, PyYAML, shapely), imported only when a map is used.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import InputError
from .polygons import Polygon, PolygonSet

__all__ = ["MapError", "OccupancyGrid", "load_map", "grid_from_pixels", "grid_edges", "grid_polygons"]

_MAP_KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}
_MODES = ("trinary", "scale")
#: map_server's defaults for the thresholds.
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196


class MapError(InputError):
    """A bad map file; the message names the file and the field."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """An occupancy grid; ``cells`` (rows, cols) bool, True = obstacle, row 0 at the bottom.

    ``unknown`` marks the cells that are obstacles because they are unknown.
    ``resolution_m``: cell side (m); ``origin_m``: (x, y) of the lower-left corner (m).
    ``source``: the YAML file it came from ('' when built in memory).
    """

    cells: np.ndarray
    resolution_m: float
    origin_m: tuple[float, float]
    unknown: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        cells = np.asarray(self.cells, dtype=bool)
        if cells.ndim != 2 or cells.size == 0:
            raise MapError("cells: expected a non-empty 2-D array")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise MapError(f"resolution: must be > 0, got {self.resolution_m}")
        cells.setflags(write=False)
        object.__setattr__(self, "cells", cells)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """xmin, xmax, ymin, ymax of the image, m."""
        rows, cols = self.cells.shape
        x0, y0 = self.origin_m
        return (x0, x0 + cols * self.resolution_m, y0, y0 + rows * self.resolution_m)

    def cell_of(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cell holding each point (N, 2); may lie outside the image."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        col = np.floor((p[:, 0] - self.origin_m[0]) / self.resolution_m).astype(int)
        row = np.floor((p[:, 1] - self.origin_m[1]) / self.resolution_m).astype(int)
        return row, col

    @cached_property
    def edges(self) -> PolygonSet:
        """The obstacle region's boundary (see :func:`grid_edges`)."""
        return grid_edges(self)

    @cached_property
    def component_points_m(self) -> np.ndarray:
        """The centre of one cell of each 8-connected piece of obstacle cells: (n, 2), m."""
        from scipy import ndimage

        labels, n = ndimage.label(self.cells, structure=np.ones((3, 3), dtype=int))
        flat = labels.ravel()
        nz = np.flatnonzero(flat)
        _, first = np.unique(flat[nz], return_index=True)
        row, col = np.divmod(nz[first], self.cells.shape[1])
        return (np.column_stack([col, row]) + 0.5) * self.resolution_m + self.origin_m

    @cached_property
    def polygons(self) -> tuple[Polygon, ...]:
        """The obstacle region as merged polygons (see :func:`grid_polygons`)."""
        return grid_polygons(self)


# ----------------------------------------------------------------------------- loading


def _map_number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{where}: expected a finite number, got {value!r}"[:120])
    return float(value)


def grid_from_pixels(pixels: np.ndarray, resolution_m: float, origin_m=(0.0, 0.0), *,
                     occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
                     free_thresh: float = DEFAULT_FREE_THRESH, negate: bool = False,
                     source: str = "") -> OccupancyGrid:
    """An :class:`OccupancyGrid` from 8-bit grey ``pixels`` (rows, cols), top row first.

    map_server trinary semantics (module docstring); unknown cells are obstacles.
    """
    v = np.asarray(pixels)
    if v.dtype == np.uint8:  # the formula once per grey level, then a table look-up
        level = np.arange(256.0)
        p = level / 255.0 if negate else (255.0 - level) / 255.0
        occ_lut, unk_lut = p > occupied_thresh, ~(p > occupied_thresh) & ~(p < free_thresh)
        occupied, unknown = occ_lut[v], unk_lut[v]
    else:
        v = v.astype(float)
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        occupied = p > occupied_thresh
        unknown = ~occupied & ~(p < free_thresh)
    cells = np.flipud(occupied | unknown)
    return OccupancyGrid(cells=cells, resolution_m=float(resolution_m),
                         origin_m=(float(origin_m[0]), float(origin_m[1])),
                         unknown=np.flipud(unknown), source=source)


def _read_pixels(path: Path, where: str) -> np.ndarray:
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - depends on the install
        raise MapError(f"{where}: reading map images needs Pillow (pip install 'diffdrive-path-toolkit[maps]')") from None
    try:
        with Image.open(path) as img:
            img.load()
            mode = img.mode
            if mode in ("1", "L", "P", "LA", "PA"):
                arr = np.asarray(img if mode == "L" else img.convert("L"))
            elif mode in ("RGB", "RGBA", "RGBX"):
                arr = np.asarray(img.convert("RGB"), dtype=float).mean(axis=2)
            else:
                raise MapError(f"{where}: unsupported image mode {mode} (use 8-bit grey or RGB)")
    except FileNotFoundError:
        raise MapError(f"{where}: no such file {path}") from None
    except MapError:
        raise
    except (OSError, ValueError) as exc:
        raise MapError(f"{where}: cannot read image {path} ({exc.__class__.__name__})") from None
    return arr


def load_map(path: str | os.PathLike) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + image); raises :class:`MapError` naming the field."""
    p = Path(path)
    try:
        import yaml
    except ImportError:  # pragma: no cover - depends on the install
        raise MapError(f"{p}: reading maps needs PyYAML (pip install 'diffdrive-path-toolkit[maps]')") from None
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MapError(f"{p}: no such map file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{p}: cannot read ({exc.__class__.__name__})") from None
    except yaml.YAMLError as exc:
        raise MapError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise MapError(f"{p}: expected a YAML mapping")
    unknown = sorted(set(data) - _MAP_KEYS)
    if unknown:
        raise MapError(f"{p}: {unknown[0]}: unknown key (allowed: {', '.join(sorted(_MAP_KEYS))})")
    for key in ("image", "resolution", "origin"):
        if key not in data:
            raise MapError(f"{p}: {key}: missing required key")
    if not isinstance(data["image"], str) or not data["image"]:
        raise MapError(f"{p}: image: expected a file name")
    resolution = _map_number(data["resolution"], f"{p}: resolution")
    if resolution <= 0:
        raise MapError(f"{p}: resolution: must be > 0, got {resolution}")
    origin = data["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{p}: origin: expected [x, y, yaw]")
    ox, oy, yaw = (_map_number(v, f"{p}: origin[{i}]") for i, v in enumerate(origin))
    if yaw != 0.0:
        raise MapError(f"{p}: origin[2]: a rotated map (yaw {yaw}) is not supported; rotate the image instead")
    occ = _map_number(data.get("occupied_thresh", DEFAULT_OCCUPIED_THRESH), f"{p}: occupied_thresh")
    free = _map_number(data.get("free_thresh", DEFAULT_FREE_THRESH), f"{p}: free_thresh")
    if not 0.0 <= free <= occ <= 1.0:
        raise MapError(f"{p}: free_thresh, occupied_thresh: need 0 <= free_thresh <= occupied_thresh <= 1, "
                       f"got {free}, {occ}")
    negate = data.get("negate", 0)
    if negate not in (0, 1) or (not isinstance(negate, (bool, int))):
        raise MapError(f"{p}: negate: expected 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in _MODES:
        raise MapError(f"{p}: mode: expected one of {', '.join(_MODES)}, got {mode!r}")
    image = Path(data["image"])
    image = image if image.is_absolute() else p.parent / image
    pixels = _read_pixels(image, f"{p}: image")
    return grid_from_pixels(pixels, resolution, (ox, oy), occupied_thresh=occ, free_thresh=free,
                            negate=bool(negate), source=str(p))


# ----------------------------------------------------------------------------- geometry


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along axis 1 of a 2-D bool array: (line, start, stop)."""
    m = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    m[:, 1:-1] = mask
    d = np.diff(m, axis=1)
    flat = np.flatnonzero(d)  # row-major: in each line, a start then its stop
    line, pos = np.divmod(flat, d.shape[1])
    return line[0::2], pos[0::2], pos[1::2]


#: lattice-corner code (bit 0: cell below-left, 1: below-right, 2: above-right, 3: above-left
#: is an obstacle) -> cone start angles (in units of pi/2) of the convex corners there
_CORNER_CONES = {1: (0,), 2: (1,), 4: (2,), 8: (3,), 5: (0, 2), 10: (1, 3)}


def grid_edges(grid: OccupancyGrid) -> PolygonSet:
    """Boundary of the obstacle cells as one-owner edges, and its convex corners.

    An edge lies between an obstacle cell and a free one (outside the image counts
    as free here, so obstacle cells on the image border get their border edges and
    every boundary curve is closed); collinear unit edges are merged into runs. A
    lattice point with one obstacle cell of its four (or two diagonal ones) is a
    convex corner; its cone of outward normals is the quadrant opposite the cell.
    """
    occ = np.pad(grid.cells, 1)  # (R+2, C+2); padded index i is lattice line i-1
    res, (ox, oy) = grid.resolution_m, grid.origin_m
    # horizontal edges: h[i, j] between padded rows i and i+1, at y = i, x in [j-1, j]
    li, st, sp = _runs(occ[1:, :] != occ[:-1, :])
    ha, hb = np.column_stack([st - 1, li]), np.column_stack([sp - 1, li])
    # vertical edges: v[j, i] between padded columns j and j+1, at x = j, y in [i-1, i]
    li, st, sp = _runs(np.ascontiguousarray((occ[:, 1:] != occ[:, :-1]).T))
    va, vb = np.column_stack([li, st - 1]), np.column_stack([li, sp - 1])
    a = np.concatenate([ha, va]).astype(float) * res + (ox, oy)
    b = np.concatenate([hb, vb]).astype(float) * res + (ox, oy)
    o8 = occ.astype(np.uint8)
    code = o8[:-1, :-1] | (o8[:-1, 1:] << 1) | (o8[1:, 1:] << 2) | (o8[1:, :-1] << 3)
    lut = np.zeros(16, dtype=bool)
    lut[list(_CORNER_CONES)] = True
    flat = np.flatnonzero(lut[code])
    ci, cj = np.divmod(flat, code.shape[1])
    pts, cone = [], []
    for key, quads in _CORNER_CONES.items():
        sel = code.ravel()[flat] == key
        for q in quads:
            pts.append(np.column_stack([cj[sel], ci[sel]]))
            cone.append(np.full(int(sel.sum()), q * 0.5 * math.pi))
    corners = np.concatenate(pts).astype(float) * res + (ox, oy)
    return PolygonSet(a, b, np.zeros(len(a), dtype=int), 1 if len(a) else 0,
                      corners, np.zeros(len(corners), dtype=int), np.concatenate(cone),
                      np.full(len(corners), 0.5 * math.pi))


def grid_polygons(grid: OccupancyGrid) -> tuple[Polygon, ...]:
    """The obstacle cells merged into polygons (with holes), exact.

    Row runs of obstacle cells, stacked where consecutive rows have the same run,
    are rectangles that tile the region without overlap; their union is
    computed in integer cell coordinates (exact in floating point) and then scaled.
    """
    import shapely

    li, st, sp = _runs(grid.cells)
    if len(li) == 0:
        return ()
    key = st.astype(np.int64) * (grid.shape[1] + 2) + sp
    order = np.lexsort((li, key))
    li, st, sp, key = li[order], st[order], sp[order], key[order]
    new = np.r_[True, (key[1:] != key[:-1]) | (li[1:] != li[:-1] + 1)]
    group = np.cumsum(new) - 1
    y0 = li[new]
    y1 = np.zeros(group[-1] + 1, dtype=int)
    np.maximum.at(y1, group, li + 1)
    boxes = shapely.box(st[new], y0, sp[new], y1)
    merged = shapely.union_all(boxes, grid_size=1.0)
    parts = getattr(merged, "geoms", [merged])
    res, (ox, oy) = grid.resolution_m, grid.origin_m

    def world(ring):
        xy = np.asarray(ring.coords)[:-1]
        return tuple(map(tuple, (xy * res + (ox, oy)).tolist()))

    return tuple(Polygon(world(g.exterior), tuple(world(h) for h in g.interiors)) for g in parts if not g.is_empty)
