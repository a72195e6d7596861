"""Figures people read without the code: labels, units, limits, the feasible length; no backend chosen."""
import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.figure import Figure  # noqa: E402

from toolkit import (Robot, WheelProfile, bundled_path, load_scenario, plan, plot_convergence,  # noqa: E402
                     plot_paths, plot_wheel_profile)


@pytest.fixture(autouse=True)
def no_backend_choice(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("the library must not choose a matplotlib backend")

    monkeypatch.setattr(matplotlib, "use", refuse)


def _profile(v_right, v_left, ts=0.2, r=0.075):
    n = len(v_right)
    z = np.zeros(n)
    vr, vl = np.asarray(v_right, float), np.asarray(v_left, float)
    return WheelProfile(t_s=np.arange(n) * ts, x_m=z, y_m=z, theta_rad=z, v_mps=(vr + vl) / 2,
                        omega_radps=(vr - vl) / 0.39, v_right_mps=vr, v_left_mps=vl,
                        w_right_radps=vr / r, w_left_radps=vl / r)


def test_wheel_plot_draws_the_limits_with_units():
    robot = Robot()
    prof = _profile([0.1, 0.3, 0.5, 0.5, 0.2, 0.0], [0.1, 0.3, 0.4, 0.5, 0.3, 0.0])
    axes = plot_wheel_profile(prof, robot=robot, axes=Figure().subplots(3, 1))
    limits = {0: robot.max_wheel_speed_mps, 1: robot.max_wheel_speed_mps / robot.wheel_radius_m,
              2: robot.max_wheel_accel_mps2}
    for i, ax in enumerate(axes):
        assert "(" in ax.get_ylabel() and ")" in ax.get_ylabel()  # a unit
        levels = sorted({round(float(y), 9) for ln in ax.get_lines() for y in np.unique(ln.get_ydata())
                         if len(np.unique(ln.get_ydata())) == 1})
        assert levels == [round(-limits[i], 9), round(limits[i], 9)], (i, levels)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any(t.startswith("limit") for t in labels) and any("right" in t for t in labels)
    assert axes[-1].get_xlabel() == "t (s)"
    # the acceleration panel shows the step changes over Ts, the first from rest: 0.1 / 0.2 = 0.5 m/s^2
    right = next(ln for ln in axes[2].get_lines() if ln.get_label() == "right")
    assert np.allclose(right.get_ydata(), [0.5, 1.0, 1.0, 0.0, -1.5, -1.0])


def test_convergence_plot_shows_the_reported_feasible_length():
    scen = load_scenario(bundled_path("paper_experiment1"))
    res = plan(scen, "pso", seed=0, pop_size=20, max_iter=30)
    ax = plot_convergence({"pso": res.feasible_history_m}, ax=Figure().subplots(), reference_m=6.2625)
    (curve,) = [ln for ln in ax.get_lines() if ln.get_label() == "pso"]
    y = np.asarray(curve.get_ydata(), float)
    assert np.isnan(y[~np.isfinite(res.feasible_history_m)]).all()  # no path yet: nothing drawn
    if res.valid:
        assert y[-1] == pytest.approx(res.length_m)
    assert "length" in ax.get_ylabel() and "(m)" in ax.get_ylabel()
    assert any("exact" in t.get_text() and "6.263" in t.get_text() for t in ax.get_legend().get_texts())


def test_map_legend_has_the_clearance_ring_and_every_path(tmp_path):
    scen = load_scenario(bundled_path("paper_experiment2"))
    path = np.array([scen.start_m, scen.goal_m])
    ax = plot_paths(scen, {"straight": path}, ax=Figure().subplots())
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"clearance {scen.clearance_m:.2f} m" in labels
    assert {"obstacle", "start", "goal", "straight", "moving obstacle at t = 0"} <= set(labels)
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    out = tmp_path / "map.png"
    plot_paths(scen, {"straight": path}, path=out)  # saved without pyplot's figure manager
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _pixel_grey(fig, ax, x_m, y_m):
    """Grey level (0..255) of the rendered figure at the world point (x_m, y_m)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    px, py = ax.transData.transform((x_m, y_m))
    return float(rgba[int(rgba.shape[0] - py), int(px), :3].mean())


def test_grid_is_drawn_at_its_origin_and_resolution_y_up():
    from toolkit.maps import OccupancyGrid
    from toolkit.plot import GridShades, draw_grid

    # 2 rows x 3 cols of 0.5 m at origin (1, 2); row 0 is the bottom: occupied, free, unknown
    cells = np.array([[True, False, True], [False, False, False]])
    unknown = np.array([[False, False, True], [False, False, False]])
    grid = OccupancyGrid(cells=cells, resolution_m=0.5, origin_m=(1.0, 2.0), unknown=unknown)
    fig = Figure(figsize=(4, 4), dpi=100)
    ax = fig.subplots()
    img = draw_grid(ax, grid)
    ax.set_xlim(0.5, 3.0)
    ax.set_ylim(1.5, 3.5)
    assert tuple(img.get_extent()) == (1.0, 2.5, 2.0, 3.0)
    shades = GridShades()
    expect = {(1.25, 2.25): shades.occupied, (1.75, 2.25): shades.free, (2.25, 2.25): shades.unknown,
              (1.25, 2.75): shades.free, (2.25, 2.75): shades.free}
    for (x, y), level in expect.items():
        assert abs(_pixel_grey(fig, ax, x, y) - 255 * level) <= 3, (x, y)
    # near the cell edges: 2 cm inside the occupied cell and 2 cm past it (x = 1.5 is its right edge)
    assert abs(_pixel_grey(fig, ax, 1.48, 2.25) - 255 * shades.occupied) <= 3
    assert abs(_pixel_grey(fig, ax, 1.52, 2.25) - 255 * shades.free) <= 3
    labels = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
    assert labels == ["occupied cells", "unknown cells (obstacles)"]


def test_map_scene_plot_has_grid_polygons_and_paths(tmp_path):
    scen = load_scenario(bundled_path("office"))
    ax = plot_paths(scen, {"a": np.array([scen.start_m, scen.goal_m])}, ax=Figure().subplots())
    assert len(ax.images) == 1 and tuple(ax.images[0].get_extent()) == scen.occupancy_grid.bounds_m
    room = load_scenario(bundled_path("polygon_room"))
    ax = plot_paths(room, {"a": np.array([room.start_m, room.goal_m])}, ax=Figure().subplots())
    filled = [p for p in ax.patches if p.get_label() == "polygon" or type(p).__name__ == "PathPatch"]
    assert len(filled) == len(room.polygons)
    assert "a" in [t.get_text() for t in ax.get_legend().get_texts()]
