"""Figures of a run with moving obstacles (analogues of the paper's Figs 9-12).

:func:`plot_avoidance` draws three panels: the paths in space (nominal and executed path,
the obstacles' tracks with their discs at a few times, the safety circle ``N`` at the
closest approach, the windows of re-optimised plans), the centre-to-centre distance to
each obstacle over time with ``N`` and the contact distance drawn and the triggers marked,
and the right/left wheel speeds of the executed run against the nominal profile (the
paper's Figs 10-12 a). :func:`plot_snapshots` draws a strip of snapshots of the encounter.
"""
from __future__ import annotations

import os

import numpy as np

from ..plot import draw_scenario, save_figure
from ..scenario import Scenario
from .monitor import contact_distance
from .types import AvoidanceRun

__all__ = ["plot_avoidance", "plot_snapshots"]

_ACTION_COLOURS = {"speed_up": "tab:green", "slow_down": "tab:orange", "replan": "tab:purple", "none": "tab:red"}


def plot_avoidance(run: AvoidanceRun, scenario: Scenario, path: str | os.PathLike | None = None, *,
                   title: str | None = None, axes=None):
    """Paths with obstacle tracks, distance over time, wheel speeds; save to ``path`` if given.

    ``axes``: three axes (map, distance, wheel speeds) to draw on. Returns those three axes.
    """
    from matplotlib.patches import Circle as CirclePatch

    import matplotlib.pyplot as plt  # lazy: matplotlib is an extra; the backend is matplotlib's choice
    if axes is None:
        fig = plt.figure(figsize=(13, 5.2))
        gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.5])
        ax_map = fig.add_subplot(gs[:, 0])
        ax_d = fig.add_subplot(gs[0, 1])
        ax_v = fig.add_subplot(gs[1, 1], sharex=ax_d)
    else:
        ax_map, ax_d, ax_v = axes
        fig = ax_map.figure
    s = run.summary
    N = scenario.safety_distance_m
    prof = run.profile
    # -- map
    draw_scenario(ax_map, scenario, moving=False)
    ax_map.plot(*run.nominal_path_m.T, "--", color="0.4", lw=1.2, label="nominal path", zorder=3)
    ax_map.plot(*run.executed_path_m.T, color="tab:blue", lw=1.8, label="executed", zorder=4)
    first = True
    for p in run.plans:
        if p["kind"] == "replan":
            pl = np.asarray(p["polyline"])
            n = min(len(pl), 200)
            ax_map.plot(pl[:n, 0], pl[:n, 1], color="tab:purple", lw=0.8, alpha=0.6, zorder=3,
                        label="re-optimised plans" if first else None)
            first = False
    t_rows = prof.t_s
    for k, (m, tr) in enumerate(zip(scenario.moving_obstacles, run.obstacle_tracks)):
        ax_map.plot(tr[:, 0], tr[:, 1], ":", color="tab:red", lw=1.2, zorder=2,
                    label="obstacle track" if k == 0 else None)
        for t in np.linspace(t_rows[0], t_rows[-1], 5):
            c = m.position(t)
            ax_map.add_patch(CirclePatch(c, m.radius_m, color="tab:red", alpha=0.25, zorder=2))
    if s.get("min_distance_t_s") is not None:
        t_min = s["min_distance_t_s"]
        k = s["min_distance_obstacle"]
        rxy = run.executed_path_m[int(np.argmin(np.abs(run.distance_t_s - t_min)))]
        oxy = scenario.moving_obstacles[k].position(t_min)
        ax_map.add_patch(CirclePatch(oxy, scenario.moving_obstacles[k].radius_m, color="tab:red", alpha=0.8, zorder=5))
        ax_map.add_patch(CirclePatch(rxy, N, fill=False, ls="--", color="tab:blue", lw=1.0, zorder=5))
        ax_map.plot(*rxy, "o", color="tab:blue", ms=5, zorder=6)
    ax_map.legend(fontsize=7, loc="lower left")
    # -- distance
    for k, d in enumerate(run.distance_m):
        ax_d.plot(run.distance_t_s, d, lw=1.4, label=f"obstacle {k}")
        ax_d.axhline(contact_distance(scenario, scenario.moving_obstacles[k], s.get("robot_radius_m")),
                     color="k", ls=":", lw=0.8)
    ax_d.axhline(N, color="tab:red", ls="--", lw=1.0, label=f"N = {N:.2f} m")
    for e in s["events"]:
        ax_d.axvline(e["t_s"], color=_ACTION_COLOURS.get(e["action"], "k"), lw=0.8, alpha=0.7)
    top = float(np.nanmax(run.distance_m)) if run.distance_m.size else 1.0
    ax_d.set_ylim(0, min(top, 4 * N) * 1.05 if np.isfinite(top) else 1)
    ax_d.set_ylabel("centre distance (m)")
    ax_d.legend(fontsize=7, loc="upper right")
    ax_d.grid(alpha=0.3)
    # -- wheels
    nom = run.nominal_profile
    ax_v.plot(nom.t_s, nom.v_right_mps, color="tab:blue", ls="--", lw=0.9, alpha=0.6, label="nominal V_R")
    ax_v.plot(nom.t_s, nom.v_left_mps, color="tab:orange", ls="--", lw=0.9, alpha=0.6, label="nominal V_L")
    ax_v.step(prof.t_s, prof.v_right_mps, where="post", color="tab:blue", lw=1.4, label="V_R")
    ax_v.step(prof.t_s, prof.v_left_mps, where="post", color="tab:orange", lw=1.4, label="V_L")
    ax_v.axhline(scenario.robot.max_wheel_speed_mps, color="k", ls=":", lw=0.8)
    ax_v.set_xlabel("t (s)")
    ax_v.set_ylabel("wheel speed (m/s)")
    ax_v.legend(fontsize=7, ncol=4, loc="lower center")
    ax_v.grid(alpha=0.3)
    acts = ", ".join(f"{a} x{n}" for a, n in s["actions"].items() if n)
    head = title if title is not None else f"{s['scenario']}: strategy {s['strategy']}"
    fig.suptitle(f"{head} | min distance {s['min_distance_m']} m (N = {N:g}), "
                 f"{'kept' if s['safety_kept'] else 'BREACHED'} | {s['duration_s']:.1f} s vs nominal "
                 f"{s['nominal_duration_s']:.1f} s | {acts or 'no action'}", fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return ax_map, ax_d, ax_v


def plot_snapshots(run: AvoidanceRun, scenario: Scenario, times=None, path: str | os.PathLike | None = None,
                   zoom_m: float | None = 2.0, axes=None):
    """A strip of snapshots (robot with its N circle, obstacles, paths so far) at ``times``
    (default: 5 times around the closest approach); ``zoom_m``: half-width of the view
    around the closest approach (None: whole map). ``axes``: one axis per time to draw on.
    Returns the axes."""
    from matplotlib.patches import Circle as CirclePatch

    import matplotlib.pyplot as plt  # lazy: matplotlib is an extra; the backend is matplotlib's choice
    s = run.summary
    N = scenario.safety_distance_m
    t_c = s.get("min_distance_t_s") or run.profile.duration_s / 2
    if times is None:
        times = t_c + np.array([-4.0, -2.0, 0.0, 2.0, 4.0])
    times = [float(np.clip(t, 0, run.profile.duration_s)) for t in times]
    if axes is None:
        _, axes = plt.subplots(1, len(times), figsize=(3.0 * len(times), 3.3))
    axes = np.atleast_1d(axes)
    fig = axes[0].figure
    t_f = run.distance_t_s
    xy = run.executed_path_m
    centre = xy[int(np.argmin(np.abs(t_f - t_c)))]
    for ax, t in zip(axes, times):
        draw_scenario(ax, scenario, moving=False)
        i = int(np.argmin(np.abs(t_f - t)))
        ax.plot(*run.nominal_path_m.T, "--", color="0.5", lw=0.8)
        ax.plot(*xy[:i + 1].T, color="tab:blue", lw=1.5)
        ax.add_patch(CirclePatch(xy[i], N, fill=False, ls="--", color="tab:blue", lw=0.8))
        ax.add_patch(CirclePatch(xy[i], s["robot_radius_m"], color="tab:blue", alpha=0.5))
        for m in scenario.moving_obstacles:
            ax.add_patch(CirclePatch(m.position(t), m.radius_m, color="tab:red", alpha=0.7))
            past = m.position(np.linspace(max(0.0, t - 3.0), t, 20))
            ax.plot(past[:, 0], past[:, 1], ":", color="tab:red", lw=1.0)
        if zoom_m is not None:
            ax.set_xlim(centre[0] - zoom_m, centre[0] + zoom_m)
            ax.set_ylim(centre[1] - zoom_m, centre[1] + zoom_m)
        ax.set_title(f"t = {t:.1f} s", fontsize=9)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)" if ax is axes[0] else "", fontsize=8)
        ax.tick_params(labelsize=7)
        if ax.get_legend():
            ax.get_legend().remove()
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return axes
