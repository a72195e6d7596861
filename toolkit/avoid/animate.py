"""Animation of an avoidance run: robot footprint and heading, planned and executed path,
moving obstacles with their safety circles (radius N about each centre), the time and the
current decision.

:func:`animation` builds a :class:`matplotlib.animation.FuncAnimation`; :func:`write_animation`
writes it as a GIF (Pillow), an MP4 (when ffmpeg is available) or a self-contained HTML
player (``to_jshtml``), by the file's extension. matplotlib is an optional dependency,
imported here only.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..plot import draw_scenario
from ..scenario import Scenario
from .types import AvoidanceRun

__all__ = ["avoidance_animation", "write_animation", "decision_at"]


def decision_at(run: AvoidanceRun, t_s: float) -> str:
    """The last decision taken at or before ``t_s`` ("nominal" before any)."""
    last = "nominal"
    for e in run.summary["events"]:
        if e["t_s"] <= t_s + 1e-9:
            last = e["action"] + (f" ({e['mode']})" if e.get("mode") else "") + \
                (" (best effort)" if e.get("best_effort") else "")
    return last


def _plan_at(run: AvoidanceRun, t_s: float) -> np.ndarray:
    plan = run.nominal_path_m
    for p in run.plans:
        if p["t_s"] <= t_s + 1e-9:
            plan = p["polyline"]
    return plan


def avoidance_animation(run: AvoidanceRun, scenario: Scenario, *, step: int = 1, fps: float | None = None, ax=None):
    """A FuncAnimation of ``run`` (one frame every ``step`` samples; ``fps`` default real time)."""
    import matplotlib.pyplot as plt  # lazy: matplotlib is an extra; the backend is matplotlib's choice
    from matplotlib.animation import FuncAnimation
    from matplotlib.patches import Circle

    p = run.profile
    Ts = float(p.t_s[1] - p.t_s[0]) if len(p.t_s) > 1 else 0.2
    fig, ax = (plt.subplots(figsize=(6.5, 5.5)) if ax is None else (ax.figure, ax))
    draw_scenario(ax, scenario)
    r_robot = run.summary["robot_radius_m"]
    N = scenario.safety_distance_m
    ax.plot(run.nominal_path_m[:, 0], run.nominal_path_m[:, 1], ":", color="0.5", lw=1, label="nominal path")
    planned, = ax.plot([], [], "--", color="tab:purple", lw=1.2, label="current plan")
    driven, = ax.plot([], [], "-", color="tab:blue", lw=1.5, label="executed path")
    body = Circle((p.x_m[0], p.y_m[0]), r_robot, fc="tab:blue", alpha=0.35, ec="tab:blue", label="robot footprint")
    ax.add_patch(body)
    heading, = ax.plot([], [], "-", color="k", lw=1.5, label="heading")
    obs_patches = []
    for k, track in enumerate(run.obstacle_tracks):
        rad = float(run.summary.get("obstacle_radii_m", [0.2] * len(run.obstacle_tracks))[k])
        o = Circle(track[0], rad, fc="tab:red", alpha=0.5, label="moving obstacle" if k == 0 else None)
        n_c = Circle(track[0], N, fill=False, ls="--", ec="tab:red", lw=0.8,
                     label="safety distance N" if k == 0 else None)
        ax.add_patch(o)
        ax.add_patch(n_c)
        obs_patches.append((o, n_c))
    text = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=9,
                   bbox={"fc": "white", "alpha": 0.8, "ec": "none"})
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    frames = list(range(0, len(p.t_s), max(1, int(step))))

    def draw(i):
        t = float(p.t_s[i])
        x, y, th = float(p.x_m[i]), float(p.y_m[i]), float(p.theta_rad[i])
        body.center = (x, y)
        heading.set_data([x, x + 1.5 * r_robot * math.cos(th)], [y, y + 1.5 * r_robot * math.sin(th)])
        driven.set_data(p.x_m[:i + 1], p.y_m[:i + 1])
        plan = _plan_at(run, t)
        planned.set_data(plan[:, 0], plan[:, 1])
        for (o, n_c), track in zip(obs_patches, run.obstacle_tracks):
            o.center = n_c.center = tuple(track[i])
        text.set_text(f"t = {t:5.1f} s\ndecision: {decision_at(run, t)}")
        return [body, heading, driven, planned, text] + [c for pair in obs_patches for c in pair]

    fps = 1.0 / (Ts * max(1, int(step))) if fps is None else float(fps)
    anim = FuncAnimation(fig, draw, frames=frames, interval=1000.0 / fps, blit=False)
    return anim


def write_animation(run: AvoidanceRun, scenario: Scenario, path: str | os.PathLike, *, step: int = 2) -> Path:
    """Write the animation to ``path``: ``.gif`` (Pillow), ``.mp4`` (ffmpeg) or ``.html``
    (a self-contained player). Returns the path."""
    import matplotlib.pyplot as plt
    from matplotlib import animation as mpl_animation

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".gif", ".mp4", ".html", ".htm"):
        raise InputError(f"--animate: {path}: give a .gif, .mp4 or .html file")
    if ext == ".mp4" and not mpl_animation.writers.is_available("ffmpeg"):
        raise InputError(f"--animate: {path}: MP4 needs ffmpeg, which is not installed; use .gif or .html")
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    p = run.profile
    Ts = float(p.t_s[1] - p.t_s[0]) if len(p.t_s) > 1 else 0.2
    fps = 1.0 / (Ts * max(1, int(step)))
    anim = avoidance_animation(run, scenario, step=step, fps=fps, ax=ax)
    try:
        if ext == ".gif":
            anim.save(path, writer=mpl_animation.PillowWriter(fps=fps))
        elif ext == ".mp4":
            anim.save(path, writer=mpl_animation.FFMpegWriter(fps=fps))
        else:
            path.write_text(anim.to_jshtml(fps=fps, default_mode="once"))
    finally:
        plt.close(fig)
    return path
