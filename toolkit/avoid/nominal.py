"""The nominal plan: toppra's time-optimal law along the smoothed, certified path, on the fine
plan grid (:class:`~toolkit.avoid.types.Trajectory`)."""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import InputError
from ..profile import sample_time_law
from ..scenario import Scenario
from ..timing import smooth_path, toppra_time_law, validate_robot
from .types import SUBSTEPS, Trajectory

__all__ = ["nominal_trajectory"]


def nominal_trajectory(path_m, scenario: Scenario, cruise_fraction: float = 0.7, *,
                       smoothed=None, static_margin_m: float = 0.02) -> tuple[Trajectory, Any, dict]:
    """The nominal plan: toppra's time-optimal law along the smoothed, certified path at
    ``cruise_fraction`` of the wheel speed and acceleration limits.

    Returns ``(trajectory, nominal_profile, info)``: the fine-grid :class:`Trajectory`, the
    nominal :class:`toolkit.profile.WheelProfile` at the sample time (the profile the robot
    would execute without moving obstacles) and a dict (durations, smoothing figures).
    ``static_margin_m``: the smoothed path keeps this much more than the static clearance
    where it can (:func:`toolkit.timing.smooth_path`'s ``clearance_target_m``), room for the
    tracking of the executed commands.
    """
    robot = validate_robot(scenario.robot)
    f = float(cruise_fraction)
    if not (0.05 <= f <= 1.0):
        raise InputError(f"cruise_fraction must be in [0.05, 1], got {cruise_fraction!r}")
    sm = smooth_path(path_m, scenario, clearance_target_m=static_margin_m) if smoothed is None else smoothed
    cruise = replace(robot, max_wheel_speed_mps=f * robot.max_wheel_speed_mps,
                     max_wheel_accel_mps2=f * robot.max_wheel_accel_mps2)
    law, tinfo = toppra_time_law(sm.curve, cruise)
    T = law.duration
    prof, sinfo = sample_time_law(sm.curve, law, T, robot, param="u")
    Ts = robot.sample_time_s
    h = Ts / SUBSTEPS
    n = int(math.ceil(T / h - 1e-9)) + 1
    t = h * np.arange(n)
    u, ud, _ = law.state(t)
    c = sm.curve
    pose = c.pose(u)
    d1 = c(u, 1)
    sdot = np.hypot(d1[:, 0], d1[:, 1]) * ud
    sdot[t >= T] = 0.0
    omega = c.curvature(u) * sdot
    traj = Trajectory(0.0, h, pose[:, 0], pose[:, 1], np.unwrap(pose[:, 2]), sdot, omega, T,
                      robot.wheel_base_m, "nominal")
    info = {"motion_duration_s": T, "nominal_duration_s": prof.duration_s, "timed_path_length_m": c.length_m,
            "timed_path_valid": sm.valid, "cruise_fraction": f,
            "timed_path_min_clearance_m": None if sm.certificate is None else sm.certificate.min_clearance_m,
            "tracking_deviation_m": sinfo["tracking_deviation_m"], "smoothed": sm}
    return traj, prof, info


