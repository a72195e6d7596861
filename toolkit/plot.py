"""Figures: scenario maps with paths, convergence curves. Uses the Agg backend."""
from __future__ import annotations

import os
from typing import Mapping

import numpy as np

from .scenario import Scenario

__all__ = ["draw_scenario", "plot_paths", "plot_convergence", "plot_wheel_profile", "save_figure"]


def _plt():
    import sys

    import matplotlib

    # headless by default, but never override a backend already chosen (Jupyter's inline)
    if "matplotlib.pyplot" not in sys.modules and "MPLBACKEND" not in os.environ:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_scenario(ax, scenario: Scenario, *, moving: bool = True) -> None:
    """Bounds, static obstacles (with the clearance ring), start and goal on ``ax`` (m)."""
    from matplotlib.patches import Circle as CirclePatch

    xmin, xmax, ymin, ymax = scenario.bounds_m
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    for o in scenario.obstacles:
        ax.add_patch(CirclePatch(o.center_m, o.radius_m, color="0.35", zorder=1))
        if scenario.clearance_m > 0:
            ax.add_patch(CirclePatch(o.center_m, o.radius_m + scenario.clearance_m, fill=False,
                                     ls=":", color="0.35", zorder=1))
    if moving:
        for m in scenario.moving_obstacles:
            c = m.position(0.0)
            ax.add_patch(CirclePatch(c, m.radius_m, color="tab:red", alpha=0.6, zorder=2))
    ax.plot(*scenario.start_m, "o", color="gold", mec="k", ms=9, zorder=5, label="start")
    ax.plot(*scenario.goal_m, "*", color="gold", mec="k", ms=13, zorder=5, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def save_figure(fig, path: str | os.PathLike) -> None:
    """Render ``fig`` in memory, write it safely (:func:`toolkit._io.write_bytes`: atomic
    for a regular file, no temporary file while rendering), then close it."""
    import io

    from ._io import write_bytes

    try:
        buf = io.BytesIO()
        suffix = os.path.splitext(os.fspath(path))[1].lstrip(".").lower()
        fig.savefig(buf, dpi=110, bbox_inches="tight", format=suffix if suffix in ("png", "pdf", "svg") else "png")
        write_bytes(path, buf.getvalue())
    finally:
        _plt().close(fig)


def plot_paths(scenario: Scenario, paths: Mapping[str, np.ndarray], *, title: str = "", ax=None,
               path: str | os.PathLike | None = None):
    """Draw labelled paths (each (N, 2), m) on the scenario map; save to ``path`` if given."""
    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 6.5))
    draw_scenario(ax, scenario)
    for label, p in paths.items():
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], lw=1.6, label=label, zorder=3)
    ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return ax


def plot_convergence(histories: Mapping[str, np.ndarray], *, ax=None, path=None, ylabel="best cost (m)"):
    """Best cost per iteration for each labelled run; infeasible (offset) values are hidden."""
    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 4))
    for label, h in histories.items():
        h = np.asarray(h, dtype=float)
        finite = np.where(h < 1e3 * max(np.min(h), 1e-9), h, np.nan)  # drop infeasible penalties
        ax.plot(np.arange(len(h)), finite, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return ax


def plot_wheel_profile(profile, *, title: str = "", path=None, axes=None):
    """Fig. 8 analogue: right/left wheel linear (m/s) and angular (rad/s) velocities over time."""
    plt = _plt()
    fig = None
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    t = profile.t_s
    # row k holds the command over [t_k, t_k+1): draw it as a step
    axes[0].step(t, profile.v_right_mps, where="post", label="right $V_R$")
    axes[0].step(t, profile.v_left_mps, where="post", label="left $V_L$")
    axes[0].set_ylabel("wheel speed (m/s)")
    axes[1].step(t, profile.w_right_radps, where="post", label="right $W_R$")
    axes[1].step(t, profile.w_left_radps, where="post", label="left $W_L$")
    axes[1].set_ylabel("wheel rate (rad/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        axes[0].set_title(title)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return axes
