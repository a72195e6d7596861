"""Make the bundled office floor map (data/office.yaml + data/office.pgm), seeded.

Run:  /work/venv/bin/python bench/make_office_map.py [--seed 13] [--out data]

The floor is drawn, not scanned: a 20 x 12 m building (0.05 m cells, 400 x 240 pixels)
with 0.2 m outer walls, a 2 m corridor along its middle, four rooms below it and three
above (0.1 m partition walls), one 1 m door per room into the corridor at a seeded
position, a door between the two left-hand lower rooms, rectangular furniture (desks
1.4 x 0.7 m, cabinets 0.5 x 1.2 m, seeded positions, kept 0.6 m from doors and walls)
and an unknown (grey) 0.5 m margin outside the walls, as a SLAM map has. Pixels use
map_saver's values: 254 free, 0 occupied, 205 unknown. ``office_pixels`` is also used by
``bench/maps.py`` to make larger floors (``tiles`` repeats the floor plan in x and y,
each copy with its own seeded doors and furniture).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

FREE, OCCUPIED, UNKNOWN = 254, 0, 205
RESOLUTION_M = 0.05
FLOOR_M = (20.0, 12.0)
MARGIN_M = 0.5
OUTER_WALL_M = 0.2
WALL_M = 0.1
DOOR_M = 1.0
CORRIDOR_M = (5.0, 7.0)  # y range of the corridor inside one floor tile
LOWER_WALLS_X = (5.5, 10.5, 15.5)
UPPER_WALLS_X = (7.0, 13.0)
#: endpoints that the bundled scenario uses; furniture keeps clear of them
KEEP_FREE_M = ((2.0, 2.0), (17.5, 10.0))


def _fill(img, res, x0, x1, y0, y1, value):
    """Fill the rectangle [x0, x1] x [y0, y1] (m, y up) of a top-row-first image."""
    rows = img.shape[0]
    c0, c1 = int(round(x0 / res)), int(round(x1 / res))
    r0, r1 = int(round(y0 / res)), int(round(y1 / res))
    img[rows - r1:rows - r0, c0:c1] = value


def _floor_tile(rng, img, res, ox, oy):
    """Walls, doors and furniture of one 20 x 12 m floor whose corner is (ox, oy) m."""
    w, h = FLOOR_M
    y_lo, y_hi = oy + CORRIDOR_M[0], oy + CORRIDOR_M[1]
    _fill(img, res, ox, ox + w, y_lo - WALL_M / 2, y_lo + WALL_M / 2, OCCUPIED)
    _fill(img, res, ox, ox + w, y_hi - WALL_M / 2, y_hi + WALL_M / 2, OCCUPIED)
    rooms = []
    for xs, (ya, yb) in ((LOWER_WALLS_X, (oy, y_lo)), (UPPER_WALLS_X, (y_hi, oy + h))):
        edges = [ox] + [ox + x for x in xs] + [ox + w]
        for x in xs:
            _fill(img, res, ox + x - WALL_M / 2, ox + x + WALL_M / 2, ya, yb, OCCUPIED)
        rooms += [(a, b, ya, yb) for a, b in zip(edges[:-1], edges[1:])]
    doors = []
    for (xa, xb, ya, yb) in rooms:
        door_x = float(rng.uniform(xa + 0.6, xb - 0.6 - DOOR_M))
        wall_y = y_lo if yb <= y_lo + 1e-9 else y_hi
        _fill(img, res, door_x, door_x + DOOR_M, wall_y - WALL_M, wall_y + WALL_M, FREE)
        doors.append((door_x + DOOR_M / 2, wall_y))
    # a door between the two left lower rooms
    x = ox + LOWER_WALLS_X[0]
    _fill(img, res, x - WALL_M, x + WALL_M, oy + 1.5, oy + 1.5 + DOOR_M, FREE)
    doors.append((x, oy + 2.0))
    keep = [(ox + px, oy + py) for px, py in KEEP_FREE_M] + doors
    for (xa, xb, ya, yb) in rooms:
        for size in [(1.4, 0.7), (1.4, 0.7), (0.5, 1.2)][: int(rng.integers(1, 4))]:
            sx, sy = size if rng.random() < 0.5 else size[::-1]
            for _ in range(50):
                cx = rng.uniform(xa + 0.6 + sx / 2, xb - 0.6 - sx / 2)
                cy = rng.uniform(ya + 0.6 + sy / 2, yb - 0.6 - sy / 2)
                if all(max(abs(cx - kx) - sx / 2, abs(cy - ky) - sy / 2) > 1.0 for kx, ky in keep):
                    _fill(img, res, cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2, OCCUPIED)
                    keep.append((cx, cy))
                    break


def office_pixels(seed: int = 13, tiles: tuple[int, int] = (1, 1), resolution_m: float = RESOLUTION_M) -> np.ndarray:
    """The office floor as map_saver pixels (top row first); ``tiles`` floors in x and y."""
    rng = np.random.default_rng(seed)
    w, h = FLOOR_M[0] * tiles[0], FLOOR_M[1] * tiles[1]
    cols = int(round((w + 2 * MARGIN_M) / resolution_m))
    rows = int(round((h + 2 * MARGIN_M) / resolution_m))
    img = np.full((rows, cols), UNKNOWN, dtype=np.uint8)
    m, t = MARGIN_M, OUTER_WALL_M
    _fill(img, resolution_m, m - t, m + w + t, m - t, m + h + t, OCCUPIED)
    _fill(img, resolution_m, m, m + w, m, m + h, FREE)
    for i in range(tiles[0]):
        for j in range(tiles[1]):
            _floor_tile(rng, img, resolution_m, m + i * FLOOR_M[0], m + j * FLOOR_M[1])
    return img


def write_pgm(path: Path, pixels: np.ndarray) -> None:
    """Binary PGM (P5), 8 bit."""
    rows, cols = pixels.shape
    path.write_bytes(f"P5\n{cols} {rows}\n255\n".encode() + pixels.astype(np.uint8).tobytes())


YAML = """# Office floor for path-toolkit, drawn (not scanned) by bench/make_office_map.py --seed {seed}:
# a 20 x 12 m building, corridor in the middle, 4 + 3 rooms with doors, rectangular
# furniture, a 0.5 m unknown margin. map_saver pixel values: 254 free, 0 occupied, 205 unknown.
image: office.pgm
resolution: {res}
origin: [{ox}, {oy}, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "data"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    write_pgm(out / "office.pgm", office_pixels(args.seed))
    (out / "office.yaml").write_text(YAML.format(seed=args.seed, res=RESOLUTION_M, ox=-MARGIN_M, oy=-MARGIN_M))
    print(f"wrote {out / 'office.yaml'} and {out / 'office.pgm'}")


if __name__ == "__main__":
    main()
