"""Figures: scenario maps with paths, convergence curves, wheel profiles.

A scenario is drawn with its occupancy grid (free, unknown and occupied cells in three
shades, at the map's origin and resolution, y up), its polygons and circles (with the
clearance outline) under the paths.

Every plot function takes ``ax=`` (``axes=`` for several panels), draws on it and returns
it. Without one, it makes its own figure: through pyplot (so a notebook shows it) unless it
only saves to ``path``, where a bare :class:`matplotlib.figure.Figure` is used. The library
never chooses a matplotlib backend; pyplot picks its own (Agg when there is no display).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .scenario import Scenario

__all__ = ["draw_scenario", "draw_grid", "draw_polygons", "GridShades", "plot_paths", "plot_convergence", "plot_wheel_profile", "save_figure"]


def _plt():
    import matplotlib.pyplot as plt

    return plt


def _new_axes(path, nrows: int = 1, figsize=(6, 4), **kw):
    """(fig, axes) of a new figure: pyplot's unless it is only saved to ``path``."""
    if path is not None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(nrows, 1, **kw)
    return _plt().subplots(nrows, 1, figsize=figsize, **kw)


@dataclass(frozen=True)
class GridShades:
    """Grey levels (0 black .. 1 white) of the occupancy grid's cells in a plot."""

    free: float = 1.0
    unknown: float = 0.78
    occupied: float = 0.25


def draw_grid(ax, grid, *, shades: GridShades = GridShades(), legend: bool = True):
    """The occupancy grid (:class:`toolkit.maps.OccupancyGrid`) as an image on ``ax`` (m).

    Each cell is drawn over its exact square: the image spans the grid's
    ``bounds_m`` (origin = lower-left corner of the lower-left cell, ``resolution_m``
    per cell), row 0 at the bottom (y up), without interpolation. Free, unknown and
    occupied cells get the grey levels of ``shades``; ``legend`` adds labelled proxies for
    the occupied and (if any) unknown cells. Returns the image.
    """
    cells = np.asarray(grid.cells, dtype=bool)
    unknown = np.zeros_like(cells) if grid.unknown is None else np.asarray(grid.unknown, dtype=bool)
    grey = np.where(cells, np.where(unknown, shades.unknown, shades.occupied), shades.free)
    xmin, xmax, ymin, ymax = grid.bounds_m
    img = ax.imshow(grey, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=(xmin, xmax, ymin, ymax),
                    interpolation="nearest", zorder=0)
    if legend:  # empty proxy patches: an image carries no legend entry
        from matplotlib.patches import Rectangle

        for shade, what, present in ((shades.occupied, "occupied cells", (cells & ~unknown).any()),
                                     (shades.unknown, "unknown cells (obstacles)", unknown.any())):
            if present:
                ax.add_patch(Rectangle((xmin, ymin), 0.0, 0.0, facecolor=str(shade), edgecolor="0.5", label=what))
    return img


def draw_polygons(ax, polygons, clearance_m: float = 0.0):
    """Polygons (with holes) filled on ``ax``, and their clearance outline when shapely is present."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    for i, poly in enumerate(polygons):
        verts, codes = [], []
        for ring in poly.rings:
            ring = np.asarray(ring)
            verts += [*ring, ring[0]]
            codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(ring) - 1) + [MplPath.CLOSEPOLY]
        ax.add_patch(PathPatch(MplPath(verts, codes), color="0.35", zorder=1, label="polygon" if i == 0 else None))
        if clearance_m > 0:
            try:
                import shapely
            except ImportError:  # the outline is a nicety: without the maps extra, none
                continue
            grown = shapely.Polygon(poly.vertices_m, poly.holes_m).buffer(clearance_m)
            for j, g in enumerate(getattr(grown, "geoms", [grown])):
                xy = np.asarray(g.exterior.coords)
                ax.plot(xy[:, 0], xy[:, 1], ls=":", color="0.35", lw=1, zorder=1,
                        label=f"polygon clearance {clearance_m:.2f} m" if i == 0 and j == 0 else None)


def draw_scenario(ax, scenario: Scenario, *, moving: bool = True):
    """Bounds, occupancy grid, polygons, circles (with the clearance ring), start and goal on ``ax`` (m).

    The first obstacle, clearance ring and moving obstacle carry a legend label.
    """
    from matplotlib.patches import Circle as CirclePatch

    xmin, xmax, ymin, ymax = scenario.bounds_m
    if scenario.occupancy_grid is not None:
        draw_grid(ax, scenario.occupancy_grid)
    if scenario.polygons:
        draw_polygons(ax, scenario.polygons, scenario.clearance_m)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    for i, o in enumerate(scenario.obstacles):
        ax.add_patch(CirclePatch(o.center_m, o.radius_m, color="0.35", zorder=1,
                                 label="obstacle" if i == 0 else None))
        if scenario.clearance_m > 0:
            ax.add_patch(CirclePatch(o.center_m, o.radius_m + scenario.clearance_m, fill=False, ls=":",
                                     color="0.35", zorder=1,
                                     label=f"clearance {scenario.clearance_m:.2f} m" if i == 0 else None))
    if moving:
        for i, m in enumerate(scenario.moving_obstacles):
            ax.add_patch(CirclePatch(m.position(0.0), m.radius_m, color="tab:red", alpha=0.6, zorder=2,
                                     label="moving obstacle at t = 0" if i == 0 else None))
    ax.plot(*scenario.start_m, "o", color="gold", mec="k", ms=9, zorder=5, ls="none", label="start")
    ax.plot(*scenario.goal_m, "*", color="gold", mec="k", ms=13, zorder=5, ls="none", label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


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
    """Draw labelled paths (each (N, 2), m) on the scenario map; save to ``path`` if given. Returns ``ax``."""
    fig = None
    if ax is None:
        fig, ax = _new_axes(path, figsize=(7.5, 6.5))
    draw_scenario(ax, scenario)
    for label, p in paths.items():
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], lw=1.6, label=label, zorder=3)
    if fig is not None:  # our own figure: the legend beside the map, covering nothing
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    else:
        ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return ax


def plot_convergence(histories: Mapping[str, np.ndarray], *, ax=None, path=None,
                     ylabel: str = "shortest collision-free length (m)", reference_m: float | None = None,
                     reference_label: str = "exact optimum"):
    """One labelled curve per run against the iteration; returns ``ax``.

    Meant for ``PlanResult.feasible_history_m`` (the length ``length_m`` reports, by
    iteration); non-finite values (no collision-free path yet) are left out, and so are
    infeasible offsets of a penalised cost (values above 1000 x the curve's minimum).
    ``reference_m`` draws a labelled horizontal line (e.g. the exact optimum).
    """
    fig = None
    if ax is None:
        fig, ax = _new_axes(path)
    for label, h in histories.items():
        h = np.asarray(h, dtype=float)
        finite = h[np.isfinite(h)]
        floor = max(float(finite.min()), 1e-9) if len(finite) else np.inf
        shown = np.where(np.isfinite(h) & (h < 1e3 * floor), h, np.nan)
        ax.plot(np.arange(len(h)), shown, label=label)
    if reference_m is not None:
        ax.axhline(reference_m, color="k", ls="--", lw=1, label=f"{reference_label} {reference_m:.3f} m")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return ax


def _limit_lines(ax, limit: float, label: str) -> None:
    ax.axhline(limit, color="k", ls="--", lw=0.9, label=label)
    ax.axhline(-limit, color="k", ls="--", lw=0.9)


def plot_wheel_profile(profile, *, robot=None, title: str = "", path=None, axes=None,
                       initial_wheel_speeds=(0.0, 0.0)):
    """Fig. 8 analogue: right/left wheel speed (m/s), wheel rate (rad/s) and wheel acceleration (m/s^2).

    Row k holds the commands over [t_k, t_k+1), drawn as steps; the acceleration of a step is
    its change from the previous command over Ts (the first from ``initial_wheel_speeds``, as
    :func:`toolkit.profile.check_profile` counts it). With ``robot`` the wheel speed, rate and
    acceleration limits are drawn. ``axes``: three axes (or two: no acceleration panel).
    Returns the axes.
    """
    fig = None
    if axes is None:
        fig, axes = _new_axes(path, nrows=3, figsize=(7, 7.5), sharex=True)
    t = np.asarray(profile.t_s)
    axes[0].step(t, profile.v_right_mps, where="post", label="right $V_R$")
    axes[0].step(t, profile.v_left_mps, where="post", label="left $V_L$")
    axes[0].set_ylabel("wheel speed (m/s)")
    axes[1].step(t, profile.w_right_radps, where="post", label="right $W_R$")
    axes[1].step(t, profile.w_left_radps, where="post", label="left $W_L$")
    axes[1].set_ylabel("wheel rate (rad/s)")
    if robot is not None:
        v_max = robot.max_wheel_speed_mps
        _limit_lines(axes[0], v_max, f"limit ±{v_max:g} m/s")
        _limit_lines(axes[1], v_max / robot.wheel_radius_m, f"limit ±{v_max / robot.wheel_radius_m:.3g} rad/s")
    if len(axes) > 2:
        ts = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        for v, v0, label in ((profile.v_right_mps, initial_wheel_speeds[0], "right"),
                             (profile.v_left_mps, initial_wheel_speeds[1], "left")):
            accel = np.diff(np.concatenate([[v0], v])) / ts  # the change into row k, at t_k
            axes[2].plot(t, accel, ".", ms=3, label=label)
        if robot is not None:
            a_max = robot.max_wheel_accel_mps2
            _limit_lines(axes[2], a_max, f"limit ±{a_max:g} m/s²")
        axes[2].set_ylabel("wheel accel (m/s²)")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    if title:
        axes[0].set_title(title)
    if path is not None and fig is not None:
        save_figure(fig, path)
    return axes
