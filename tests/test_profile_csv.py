"""The wheel-profile CSV's columns obey the paper's Eqs 28-31 (relations computed here):
v = (vR + vL) / 2, omega = (vR - vL) / D (erratum 1's sign), w = v / r per wheel."""
import numpy as np
import pytest

from toolkit.cli import main

ONE = {"name": "one", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5], "clearance": 0.1,
       "obstacles": [{"center": [5, 5], "radius": 1.0}],
       "robot": {"wheel_radius": 0.05, "wheel_base": 0.3, "sample_time": 0.25}}


@pytest.mark.parametrize("method", ["toppra", "ruckig"])
def test_written_csv_obeys_eqs_28_to_31(write_json, tmp_path, method):
    scen = write_json(ONE)
    ex, csv = tmp_path / "ex.json", tmp_path / "p.csv"
    assert main(["exact", str(scen), "--out", str(ex)]) == 0
    assert main(["profile", str(scen), "--from", str(ex), "--method", method, "--csv", str(csv)]) == 0
    lines = csv.read_text().splitlines()
    cols = lines[0].split(",")
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    col = {name: rows[:, i] for i, name in enumerate(cols)}
    r, D = 0.05, 0.3
    vr, vl = col["v_right_mps"], col["v_left_mps"]
    assert np.abs(vr).max() > 0.1  # the robot moves: the relations below are not 0 = 0
    assert np.allclose(col["v_mps"], (vr + vl) / 2, atol=1e-9)  # Eq 28-29 solved for v
    assert np.allclose(col["omega_radps"], (vr - vl) / D, atol=1e-9)  # Eq 4 with erratum 1's sign
    assert np.allclose(col["w_right_radps"], vr / r, atol=1e-8)  # Eqs 30-31: wheel rate = rim speed / r
    assert np.allclose(col["w_left_radps"], vl / r, atol=1e-8)
    assert np.abs(col["omega_radps"]).max() > 0.05  # it turns, so the sign of omega is tested
    # and the pose columns are the integral of (v, omega) held over each sample (Eqs 2-4)
    t, x, y, th = col["t_s"], col["x_m"], col["y_m"], col["theta_rad"]
    dt = np.diff(t)
    w = col["omega_radps"][:-1]
    v = col["v_mps"][:-1]
    th_next = th[:-1] + w * dt
    assert np.allclose(np.angle(np.exp(1j * (th[1:] - th_next))), 0, atol=1e-6)
    chord = np.where(np.abs(w) > 1e-12, 2 * v / np.where(np.abs(w) > 1e-12, w, 1) * np.sin(w * dt / 2), v * dt)
    mid = th[:-1] + w * dt / 2
    assert np.allclose(x[1:], x[:-1] + chord * np.cos(mid), atol=1e-6)
    assert np.allclose(y[1:], y[:-1] + chord * np.sin(mid), atol=1e-6)
