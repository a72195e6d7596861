"""Scenario model: bounds, start, goal, static and moving obstacles, the robot.

Everything inside is SI (m, s, rad), as ROS REP 103. A scenario file may declare
``"units": "cm"``; every length and speed in that file is then converted on load.
The file format is documented in ``docs/formats.md`` and ``docs/scenario.schema.json``.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .polygons import Polygon, PolygonSet, point_signed_distance, polygon_from_vertices

__all__ = [
    "ScenarioError",
    "Circle",
    "MovingObstacle",
    "Robot",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "save_scenario",
]

_UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}


class ScenarioError(InputError):
    """Bad scenario input. The message names the offending field, in one line."""


@dataclass(frozen=True)
class Circle:
    """A static circular obstacle. ``center_m`` (x, y) in m, ``radius_m`` in m."""

    center_m: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class MovingObstacle:
    """A moving circular obstacle.

    Either constant velocity from ``center_m`` at ``speed_mps`` along ``heading_rad``
    (the corrected Eqs 7-8: x += V cos(theta) Ts, y += V sin(theta) Ts, i.e. exact
    constant-velocity motion sampled at Ts), or a timed ``track`` of (t_s, x_m, y_m)
    rows with increasing t, linear between rows and at rest after the last (and at
    the first row's position before it).
    """

    radius_m: float
    center_m: tuple[float, float] | None = None
    speed_mps: float = 0.0
    heading_rad: float = 0.0
    track: tuple[tuple[float, float, float], ...] | None = None

    def position(self, t_s: float | np.ndarray) -> np.ndarray:
        """Centre position (m) at time(s) ``t_s``; shape ``(..., 2)``."""
        t = np.asarray(t_s, dtype=float)
        if self.track is None:
            v = self.speed_mps * np.array([math.cos(self.heading_rad), math.sin(self.heading_rad)])
            return np.asarray(self.center_m) + t[..., None] * v
        rows = np.asarray(self.track, dtype=float)
        x = np.interp(t, rows[:, 0], rows[:, 1])
        y = np.interp(t, rows[:, 0], rows[:, 2])
        return np.stack([x, y], axis=-1)

    def velocity(self, t_s: float | np.ndarray) -> np.ndarray:
        """Velocity (m/s) at time(s) ``t_s``; shape ``(..., 2)``."""
        t = np.asarray(t_s, dtype=float)
        if self.track is None:
            v = self.speed_mps * np.array([math.cos(self.heading_rad), math.sin(self.heading_rad)])
            return np.broadcast_to(v, t.shape + (2,)).copy()
        rows = np.asarray(self.track, dtype=float)
        seg = np.clip(np.searchsorted(rows[:, 0], t, side="right") - 1, 0, len(rows) - 2) if len(rows) > 1 else None
        out = np.zeros(t.shape + (2,))
        if seg is None:
            return out
        dt = rows[seg + 1, 0] - rows[seg, 0]
        vel = (rows[seg + 1, 1:] - rows[seg, 1:]) / dt[..., None]
        inside = (t >= rows[0, 0]) & (t < rows[-1, 0])
        out[inside] = vel[inside]
        return out

    @property
    def max_speed_mps(self) -> float:
        if self.track is None:
            return float(self.speed_mps)
        rows = np.asarray(self.track, dtype=float)
        if len(rows) < 2:
            return 0.0
        d = np.hypot(np.diff(rows[:, 1]), np.diff(rows[:, 2]))
        return float(np.max(d / np.diff(rows[:, 0])))


@dataclass(frozen=True)
class Robot:
    """Differential-drive robot. Defaults: the paper's r = 0.075 m, D = 0.39 m, Ts = 0.2 s.

    The paper gives no speed, acceleration or jerk limits; the defaults here
    (0.5 m/s, 1.0 m/s^2, 5.0 m/s^3 at each wheel rim) are this toolkit's choice.
    """

    wheel_radius_m: float = 0.075
    wheel_base_m: float = 0.39
    max_wheel_speed_mps: float = 0.5
    max_wheel_accel_mps2: float = 1.0
    max_wheel_jerk_mps3: float = 5.0
    sample_time_s: float = 0.2


@dataclass(frozen=True)
class Scenario:
    """A planning problem in SI units.

    A path is valid when every point lies inside ``bounds_m`` and at distance
    >= radius + ``clearance_m`` from every static obstacle centre, and at distance
    >= ``clearance_m`` from every polygon and every obstacle cell of the map.
    """

    name: str
    bounds_m: tuple[float, float, float, float]  # xmin, xmax, ymin, ymax
    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    obstacles: tuple[Circle, ...] = ()
    clearance_m: float = 0.0
    moving_obstacles: tuple[MovingObstacle, ...] = ()
    safety_distance_m: float = 0.75
    robot: Robot = field(default_factory=Robot)
    description: str = ""
    polygons: tuple[Polygon, ...] = ()
    occupancy_grid: Any = None  # toolkit.maps.OccupancyGrid or None

    @cached_property
    def polygon_set(self) -> PolygonSet | None:
        """Edges of the polygons (owners 0..n-1) then of the map (owner n); None if neither."""
        if not self.polygons and self.occupancy_grid is None:
            return None
        out = PolygonSet.from_polygons(self.polygons)
        if self.occupancy_grid is not None:
            out = out.concat(self.occupancy_grid.edges)
        return out

    @cached_property
    def centers_m(self) -> np.ndarray:
        """Static obstacle centres, shape (K, 2), m."""
        return np.array([o.center_m for o in self.obstacles], dtype=float).reshape(-1, 2)

    @cached_property
    def inflated_radii_m(self) -> np.ndarray:
        """Radius + clearance of each static obstacle, shape (K,), m."""
        return np.array([o.radius_m for o in self.obstacles], dtype=float) + self.clearance_m

    @property
    def lower_m(self) -> np.ndarray:
        return np.array([self.bounds_m[0], self.bounds_m[2]])

    @property
    def upper_m(self) -> np.ndarray:
        return np.array([self.bounds_m[1], self.bounds_m[3]])

    def with_changes(self, **changes: Any) -> "Scenario":
        """A copy with some fields replaced (the scenario itself is immutable)."""
        return replace(self, **changes)


# ----------------------------------------------------------------------------- loading

_TOP_KEYS = {
    "name", "units", "description", "bounds", "start", "goal", "clearance", "obstacles",
    "moving_obstacles", "safety_distance", "robot", "polygons", "map",
}
_REQUIRED = ("start", "goal", "obstacles")  # and "bounds", unless a map gives them
# robot key -> (field name, is a length/speed that scales with units, default in SI)
_ROBOT_KEYS = {
    "wheel_radius": ("wheel_radius_m", True),
    "wheel_base": ("wheel_base_m", True),
    "max_wheel_speed": ("max_wheel_speed_mps", True),
    "max_wheel_accel": ("max_wheel_accel_mps2", True),
    "max_wheel_jerk": ("max_wheel_jerk_mps3", True),
    "sample_time": ("sample_time_s", False),
}


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: expected a number, got {json.dumps(value)[:40]}")
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value}")
    return float(value)


def _point(value: Any, where: str, scale: float) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(f"{where}: expected [x, y], got {json.dumps(value)[:40]}")
    return (_number(value[0], f"{where}[0]") * scale, _number(value[1], f"{where}[1]") * scale)


def _positive(value: Any, where: str, scale: float = 1.0) -> float:
    v = _number(value, where)
    if v <= 0:
        raise ScenarioError(f"{where}: must be > 0, got {v}")
    return v * scale


def _object(value: Any, where: str, allowed: set[str], required: tuple[str, ...] = ()) -> dict:
    """Check a JSON object's keys; ``where`` is its field path ("" for the top level)."""
    if not isinstance(value, dict):
        raise ScenarioError(f"{where or 'scenario'}: expected an object, got {type(value).__name__}")
    prefix = f"{where}." if where else ""
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ScenarioError(f"{prefix}{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in required:
        if key not in value:
            raise ScenarioError(f"{prefix}{key}: missing required key")
    return value


def _list(value: Any, where: str) -> list:
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: expected a list, got {type(value).__name__}")
    return value


def _moving(value: Any, where: str, scale: float) -> MovingObstacle:
    d = _object(value, where, {"center", "radius", "speed", "heading", "track"}, ("radius",))
    radius = _positive(d["radius"], f"{where}.radius", scale)
    if "track" in d:
        if any(k in d for k in ("center", "speed", "heading")):
            raise ScenarioError(f"{where}.track: give either track or center/speed/heading, not both")
        rows = _list(d["track"], f"{where}.track")
        if not rows:
            raise ScenarioError(f"{where}.track: must have at least one [t, x, y] row")
        track = []
        for i, row in enumerate(rows):
            w = f"{where}.track[{i}]"
            if not isinstance(row, (list, tuple)) or len(row) != 3:
                raise ScenarioError(f"{w}: expected [t, x, y]")
            t = _number(row[0], f"{w}[0]")
            if track and t <= track[-1][0]:
                raise ScenarioError(f"{w}[0]: times must increase, got {t} after {track[-1][0]}")
            track.append((t, _number(row[1], f"{w}[1]") * scale, _number(row[2], f"{w}[2]") * scale))
        return MovingObstacle(radius_m=radius, track=tuple(track))
    for key in ("center", "speed", "heading"):
        if key not in d:
            raise ScenarioError(f"{where}.{key}: missing required key (or give a track)")
    speed = _number(d["speed"], f"{where}.speed")
    if speed < 0:
        raise ScenarioError(f"{where}.speed: must be >= 0, got {speed}")
    return MovingObstacle(
        radius_m=radius,
        center_m=_point(d["center"], f"{where}.center", scale),
        speed_mps=speed * scale,
        heading_rad=_number(d["heading"], f"{where}.heading"),
    )


def _polygons(value: Any, scale: float) -> tuple[Polygon, ...]:
    out = []
    for i, item in enumerate(_list(value, "polygons")):
        w = f"polygons[{i}]"
        pd = _object(item, w, {"vertices"}, ("vertices",))
        out.append(polygon_from_vertices(_list(pd["vertices"], f"{w}.vertices"), w, scale))
    return tuple(out)


def _map(value: Any, base_dir: str | os.PathLike | None):
    if not isinstance(value, str) or not value:
        raise ScenarioError("map: expected the path of a ROS map YAML file")
    from .maps import load_map

    path = Path(value)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return load_map(path)


def _bounds_within_map(bounds, grid) -> None:
    gx0, gx1, gy0, gy1 = grid.bounds_m
    x0, x1, y0, y1 = bounds
    tol = 1e-9 * max(gx1 - gx0, gy1 - gy0)
    if x0 < gx0 - tol or x1 > gx1 + tol or y0 < gy0 - tol or y1 > gy1 + tol:
        raise ScenarioError(f"bounds: extend beyond the map's extent x [{gx0}, {gx1}], y [{gy0}, {gy1}] m "
                            "(outside the image is unknown)")


def _check_free_of_polygons(scen: Scenario) -> None:
    obst = scen.polygon_set
    if obst is None:
        return
    ends = np.array([scen.start_m, scen.goal_m])
    gap = point_signed_distance(ends, obst) - scen.clearance_m  # (2, K)
    for row, label in enumerate(("start", "goal")):
        k = int(np.argmin(gap[row]))
        if gap[row, k] < 0:
            what = f"polygons[{k}]" if k < len(scen.polygons) else "an occupied or unknown map cell"
            raise ScenarioError(f"{label}: lies inside {what} inflated by the clearance")


def scenario_from_dict(data: Any, default_name: str = "scenario", base_dir: str | os.PathLike | None = None) -> Scenario:
    """Build and validate a :class:`Scenario` from the JSON contract (any units).

    ``base_dir``: the directory a relative ``map`` path is resolved against (the
    scenario file's; the working directory when None).
    """
    d = _object(data, "", _TOP_KEYS, _REQUIRED)
    grid = _map(d["map"], base_dir) if "map" in d else None
    if "bounds" not in d and grid is None:
        raise ScenarioError("bounds: missing required key")
    units = d.get("units", "m")
    if units not in _UNIT_SCALE:
        raise ScenarioError(f"units: expected one of {sorted(_UNIT_SCALE)}, got {json.dumps(units)[:40]}")
    s = _UNIT_SCALE[units]
    name = d.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ScenarioError("name: expected a non-empty string")
    description = d.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError("description: expected a string")

    b = _object(d["bounds"], "bounds", {"x", "y"}, ("x", "y")) if "bounds" in d else {
        "x": [grid.bounds_m[0] / s, grid.bounds_m[1] / s], "y": [grid.bounds_m[2] / s, grid.bounds_m[3] / s]}
    bx = _list(b["x"], "bounds.x")
    by = _list(b["y"], "bounds.y")
    if len(bx) != 2 or len(by) != 2:
        raise ScenarioError("bounds: x and y must each be [min, max]")
    xmin, xmax = (_number(v, f"bounds.x[{i}]") * s for i, v in enumerate(bx))
    ymin, ymax = (_number(v, f"bounds.y[{i}]") * s for i, v in enumerate(by))
    if xmin >= xmax:
        raise ScenarioError(f"bounds.x: min must be < max, got [{bx[0]}, {bx[1]}]")
    if ymin >= ymax:
        raise ScenarioError(f"bounds.y: min must be < max, got [{by[0]}, {by[1]}]")

    clearance = _number(d.get("clearance", 0), "clearance") * s
    if clearance < 0:
        raise ScenarioError(f"clearance: must be >= 0, got {d['clearance']}")
    obstacles = []
    for i, o in enumerate(_list(d["obstacles"], "obstacles")):
        w = f"obstacles[{i}]"
        od = _object(o, w, {"center", "radius"}, ("center", "radius"))
        obstacles.append(Circle(_point(od["center"], f"{w}.center", s), _positive(od["radius"], f"{w}.radius", s)))
    moving = tuple(_moving(o, f"moving_obstacles[{i}]", s)
                   for i, o in enumerate(_list(d.get("moving_obstacles", []), "moving_obstacles")))
    safety = _number(d.get("safety_distance", 0.75 / s), "safety_distance") * s
    if safety < 0:
        raise ScenarioError(f"safety_distance: must be >= 0, got {d['safety_distance']}")

    robot_kwargs = {}
    rd = _object(d.get("robot", {}), "robot", set(_ROBOT_KEYS))
    for key, (fname, scales) in _ROBOT_KEYS.items():
        if key in rd:
            robot_kwargs[fname] = _positive(rd[key], f"robot.{key}", s if scales else 1.0)
    robot = Robot(**robot_kwargs)

    scen = Scenario(
        name=name, bounds_m=(xmin, xmax, ymin, ymax),
        start_m=_point(d["start"], "start", s), goal_m=_point(d["goal"], "goal", s),
        obstacles=tuple(obstacles), clearance_m=clearance, moving_obstacles=moving,
        safety_distance_m=safety, robot=robot, description=description,
        polygons=_polygons(d.get("polygons", []), s), occupancy_grid=grid,
    )
    if grid is not None:
        _bounds_within_map(scen.bounds_m, grid)
    for label in ("start", "goal"):
        p = np.array(getattr(scen, f"{label}_m"))
        if np.any(p < scen.lower_m) or np.any(p > scen.upper_m):
            raise ScenarioError(f"{label}: {list(d[label])} lies outside the bounds")
        if len(obstacles):
            gap = np.hypot(*(scen.centers_m - p).T) - scen.inflated_radii_m
            k = int(np.argmin(gap))
            if gap[k] < 0:
                raise ScenarioError(f"{label}: lies inside obstacles[{k}] inflated by the clearance")
    _check_free_of_polygons(scen)
    return scen


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Load a scenario JSON file; raises :class:`ScenarioError` naming the problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot read ({exc.__class__.__name__})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    return scenario_from_dict(data, default_name=p.stem, base_dir=p.parent)


def scenario_to_dict(scen: Scenario) -> dict:
    """The JSON contract of ``scen``, in metres."""
    r = scen.robot
    out: dict[str, Any] = {
        "name": scen.name,
        "units": "m",
        "bounds": {"x": [scen.bounds_m[0], scen.bounds_m[1]], "y": [scen.bounds_m[2], scen.bounds_m[3]]},
        "start": list(scen.start_m),
        "goal": list(scen.goal_m),
        "clearance": scen.clearance_m,
        "obstacles": [{"center": list(o.center_m), "radius": o.radius_m} for o in scen.obstacles],
        "moving_obstacles": [
            ({"radius": m.radius_m, "track": [list(row) for row in m.track]} if m.track is not None else
             {"center": list(m.center_m), "radius": m.radius_m, "speed": m.speed_mps, "heading": m.heading_rad})
            for m in scen.moving_obstacles
        ],
        "safety_distance": scen.safety_distance_m,
        "robot": {"wheel_radius": r.wheel_radius_m, "wheel_base": r.wheel_base_m,
                  "max_wheel_speed": r.max_wheel_speed_mps, "max_wheel_accel": r.max_wheel_accel_mps2,
                  "max_wheel_jerk": r.max_wheel_jerk_mps3, "sample_time": r.sample_time_s},
    }
    if scen.description:
        out["description"] = scen.description
    if scen.polygons:
        out["polygons"] = [{"vertices": [list(v) for v in poly.vertices_m]} for poly in scen.polygons]
    if scen.occupancy_grid is not None and scen.occupancy_grid.source:
        out["map"] = str(Path(scen.occupancy_grid.source).resolve())
    return out


def save_scenario(scen: Scenario, path: str | os.PathLike) -> None:
    """Write ``scen`` as JSON (metres), atomically."""
    from .export import write_text_atomic

    write_text_atomic(path, json.dumps(scenario_to_dict(scen), indent=2) + "\n")
