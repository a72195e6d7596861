"""Seeded random scenarios for studies and benchmarks."""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .scenario import Circle, Robot, Scenario

__all__ = ["random_scenario", "random_polygon_scenario"]


def random_scenario(seed: int, n_obstacles: int, *, bounds_m=(0.0, 6.0, 0.0, 8.0),
                    start_m=(0.75, 7.5), goal_m=(4.7, 3.0), radius_range_m=(0.2, 0.6),
                    clearance_m: float = 0.1, min_gap_m: float = 0.05, name: str | None = None,
                    max_tries: int = 20000) -> Scenario:
    """A scenario with ``n_obstacles`` circles placed uniformly at random (seeded).

    Circles do not overlap each other (gap >= ``min_gap_m`` between inflated
    circles would be too strict for clutter, so the gap is between bare circles),
    keep ``0.2 m`` plus their inflated radius away from start and goal, and lie
    inside the bounds. Defaults are the paper's workspace (6 x 8 m) and endpoints.
    """
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax = bounds_m
    ends = np.array([start_m, goal_m], dtype=float)
    centers, radii = [], []
    tries = 0
    while len(centers) < n_obstacles:
        tries += 1
        if tries > max_tries:
            raise RuntimeError(f"random_scenario: could not place {n_obstacles} obstacles (seed {seed})")
        r = rng.uniform(*radius_range_m)
        c = rng.uniform([xmin + r, ymin + r], [xmax - r, ymax - r])
        if np.min(np.hypot(*(ends - c).T)) < r + clearance_m + 0.2:
            continue
        if centers and np.min(np.hypot(*(np.array(centers) - c).T) - np.array(radii) - r) < min_gap_m:
            continue
        centers.append(c)
        radii.append(r)
    obstacles = tuple(Circle((float(c[0]), float(c[1])), float(r)) for c, r in zip(centers, radii))
    return Scenario(name=name or f"random-{n_obstacles}-seed{seed}", bounds_m=tuple(map(float, bounds_m)),
                    start_m=tuple(map(float, start_m)), goal_m=tuple(map(float, goal_m)),
                    obstacles=obstacles, clearance_m=clearance_m, robot=Robot(),
                    description=f"random_scenario(seed={seed}, n_obstacles={n_obstacles})")


def random_polygon_scenario(seed: int, n_polygons: int = 8, *, n_circles: int = 2,
                            bounds_m=(0.0, 10.0, 0.0, 8.0), start_m=(0.8, 0.8), goal_m=(9.2, 7.2),
                            size_range_m=(0.3, 1.0), clearance_m: float = 0.1, max_tries: int = 20000,
                            name: str | None = None) -> Scenario:
    """A seeded scene of ``n_polygons`` random star-shaped polygons (convex or not) and circles.

    Each polygon has 3-8 vertices at seeded angles around its centre, at radii in
    [0.4, 1] x its size (so many are concave); polygons and circles keep their
    bounding circles 0.05 m apart, 0.2 m plus clearance from start and goal, and
    inside the bounds. Units: m.
    """
    from .polygons import polygon_from_vertices

    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax = bounds_m
    ends = np.array([start_m, goal_m], dtype=float)
    placed: list[tuple[np.ndarray, float]] = []
    polygons, circles = [], []
    tries = 0
    while len(polygons) + len(circles) < n_polygons + n_circles:
        tries += 1
        if tries > max_tries:
            raise RuntimeError(f"random_polygon_scenario: could not place the obstacles (seed {seed})")
        size = rng.uniform(*size_range_m)
        c = rng.uniform([xmin + size, ymin + size], [xmax - size, ymax - size])
        if np.min(np.hypot(*(ends - c).T)) < size + clearance_m + 0.2:
            continue
        if placed and min(np.hypot(*(p - c)) - s for p, s in placed) < size + 0.05:
            continue
        placed.append((c, size))
        if len(polygons) < n_polygons:
            k = int(rng.integers(3, 9))
            th = np.sort(rng.uniform(0.0, 2 * np.pi, k))
            rad = size * rng.uniform(0.4, 1.0, k)
            verts = np.column_stack([c[0] + rad * np.cos(th), c[1] + rad * np.sin(th)])
            try:
                polygons.append(polygon_from_vertices(verts.tolist(), f"polygons[{len(polygons)}]"))
            except InputError:  # an angular gap over pi can fold the ring: draw this one again
                placed.pop()
                continue
        else:
            circles.append(Circle((float(c[0]), float(c[1])), float(size)))
    return Scenario(name=name or f"random-polygons-{n_polygons}-seed{seed}", bounds_m=tuple(map(float, bounds_m)),
                    start_m=tuple(map(float, start_m)), goal_m=tuple(map(float, goal_m)),
                    obstacles=tuple(circles), clearance_m=clearance_m, robot=Robot(), polygons=tuple(polygons),
                    description=f"random_polygon_scenario(seed={seed}, n_polygons={n_polygons})")
