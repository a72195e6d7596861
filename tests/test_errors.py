"""Issue 10: the error model, safe writes and input hardening, one audit item per test."""
import json
import math
import os
import signal
import stat
import threading
from pathlib import Path

import numpy as np
import pytest

import toolkit.cli as cli
from toolkit import _io
from toolkit.cli import main
from toolkit.errors import InputError, SolveError
from toolkit.timing import TimingError
from toolkit.scenario import Circle, MovingObstacle, Robot, Scenario, ScenarioError, load_scenario

SPARSE = "data/sparse_3.json"
ONE = {"name": "one", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5], "clearance": 0.1,
       "obstacles": [{"center": [5, 5], "radius": 1.0}]}
# a valid path through a 1e-6 m gap between two circles
GAP = {"name": "gap", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5],
       "obstacles": [{"center": [5, 4 - 0.5e-6], "radius": 1}, {"center": [5, 6 + 0.5e-6], "radius": 1}]}
GAP_PATH = {"path_m": [[1, 5], [4, 5.0], [5, 5.0000001], [6, 5], [9, 5]]}


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def sparse():
    return json.loads(open(SPARSE).read())


# ----------------------------------------------------------------------------- exit mapping

def test_input_error_is_exit_2_and_solve_error_exit_1(write_json, tmp_path, capsys):
    assert main(["exact", str(write_json(dict(ONE, clearance=-1)))]) == 2
    assert one_line(capsys.readouterr().err) == "path-toolkit exact: clearance: must be >= 0, got -1"
    scen, res = write_json(GAP, "gap.json"), write_json(GAP_PATH, "gap_path.json")
    csv = tmp_path / "p.csv"
    csv.write_text("precious\n")

    def no_law(*args, **kwargs):
        raise TimingError("toppra found no parameterisation")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("toolkit.profile.make_profile", no_law)
        assert main(["profile", str(scen), "--from", str(res), "--csv", str(csv)]) == 1  # a SolveError
    assert one_line(capsys.readouterr().err).startswith("path-toolkit profile: ")
    assert csv.read_text() == "precious\n"  # the old file is untouched by the failed run


def test_a_straight_path_through_a_micrometre_gap_profiles_and_stays_in_it(write_json, tmp_path, capsys):
    scen, res = write_json(GAP, "gap.json"), write_json(GAP_PATH, "gap_path.json")
    csv = tmp_path / "p.csv"
    assert main(["profile", str(scen), "--from", str(res), "--csv", str(csv)]) == 0
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    t, x, y, th, vr, vl = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 6], rows[:, 7]
    D = 0.39  # the default wheel base (m)
    s = np.linspace(0.0, 1.0, 201)[None, :] * np.diff(t)[:, None]  # dense times inside each interval
    v, w = ((vr + vl) / 2)[:-1, None], ((vr - vl) / D)[:-1, None]
    straight = np.abs(w) < 1e-12
    ws = np.where(straight, 1.0, w)
    th0 = th[:-1, None]
    px = np.where(straight, x[:-1, None] + v * s * np.cos(th0), x[:-1, None] + v / ws * (np.sin(th0 + w * s) - np.sin(th0)))
    py = np.where(straight, y[:-1, None] + v * s * np.sin(th0), y[:-1, None] - v / ws * (np.cos(th0 + w * s) - np.cos(th0)))
    for cy in (4 - 0.5e-6, 6 + 0.5e-6):  # the executed motion, between samples too, keeps out of both discs
        assert np.min(np.hypot(px - 5.0, py - cy)) >= 1.0 - 1e-9


def test_internal_error_is_exit_3_one_line_traceback_with_debug(monkeypatch, capsys):
    def boom(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "cmd_exact", boom)
    assert main(["exact", SPARSE]) == 3
    assert one_line(capsys.readouterr().err) == ("path-toolkit exact: internal error: ZeroDivisionError: division "
                                                 "by zero (run with --debug for the traceback)")
    for argv in (["--debug", "exact", SPARSE], ["exact", SPARSE, "--debug"]):
        assert main(argv) == 3
        err = capsys.readouterr().err
        assert "Traceback (most recent call last)" in err and "in boom" in err


@pytest.mark.parametrize("exc,code", [(MemoryError(), 3), (RecursionError("deep"), 3), (OverflowError("big"), 3),
                                      (KeyboardInterrupt(), 130), (SolveError("no luck"), 1)])
def test_every_exception_class_is_one_line(monkeypatch, capsys, exc, code):
    def raise_it(args):
        raise exc

    monkeypatch.setattr(cli, "cmd_plan", raise_it)
    assert main(["plan", SPARSE]) == code
    one_line(capsys.readouterr().err)


def test_control_characters_in_names_are_escaped(write_json, capsys):
    assert main(["exact", str(write_json(dict(ONE, name="red\x1b[31m\rname\x07")))]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out and "\x07" not in out
    assert out.startswith("red\\x1b[31m\\rname\\x07: exact shortest path")


# ----------------------------------------------------------------------------- outputs checked up front

@pytest.fixture
def no_planning(monkeypatch):
    """Any command that gets as far as planning fails the test: the check must come first."""
    import toolkit.planning

    def forbidden(*a, **k):
        raise AssertionError("the work started before the output check")

    monkeypatch.setattr(toolkit.planning, "plan", forbidden)
    monkeypatch.setattr(toolkit.planning, "_check_plan_arguments", forbidden)


@pytest.mark.parametrize("out,needle", [("", "--out: empty path"), ("{tmp}", "is a directory"),
                                        ("{tmp}/missing/x.json", "does not exist"),
                                        ("{tmp}/file.txt/x.json", "not a directory")])
def test_bad_outputs_are_refused_before_the_work(tmp_path, capsys, no_planning, out, needle):
    (tmp_path / "file.txt").write_text("x")
    target = out.format(tmp=tmp_path)
    assert main(["plan", SPARSE, "--out", target]) == 2
    line = one_line(capsys.readouterr().err)
    assert needle.lower() in line.lower() and (target in line or not target)
    assert ".tmp" not in line
    assert main(["profile", SPARSE, "--csv", str(tmp_path / "ok.csv"), "--plot", target]) == 2
    assert "--plot" in one_line(capsys.readouterr().err)
    assert main(["avoid", "data/paper_experiment2.json", "--cruise", "1e-9"]) == 2  # D5: refused at parse time
    assert "--cruise" in one_line(capsys.readouterr().err)


def test_same_file_for_two_outputs_is_refused(tmp_path, capsys, no_planning):
    f = str(tmp_path / "a")
    assert main(["avoid", "data/paper_experiment2.json", "--csv", f, "--out", f]) == 2
    assert "same file" in one_line(capsys.readouterr().err)


# ----------------------------------------------------------------------------- safe writes

def test_regular_file_is_atomic_with_open_mode(tmp_path):
    p = tmp_path / "r.json"
    old = os.umask(0o027)
    try:
        _io.write_json(p, {"a": 1})
    finally:
        os.umask(old)
    assert json.loads(p.read_text()) == {"a": 1}
    assert stat.S_IMODE(p.stat().st_mode) == 0o640  # 0666 & ~umask, as open() gives
    p.chmod(0o600)
    _io.write_json(p, {"a": 2})  # an existing file keeps its mode (open() would too)
    assert stat.S_IMODE(p.stat().st_mode) == 0o600 and json.loads(p.read_text()) == {"a": 2}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.json"]  # no temp file left


def test_symlink_writes_its_target_and_stays_a_link(tmp_path):
    target = tmp_path / "real" / "t.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert main(["exact", SPARSE, "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert json.loads(target.read_text())["valid"] is True
    assert sorted(x.name for x in target.parent.iterdir()) == ["t.json"]


def test_devices_are_written_directly_and_stay_devices(capsys):
    for dev in ("/dev/null", "/dev/full"):  # a shared machine: another process may have replaced one
        if not stat.S_ISCHR(os.stat(dev).st_mode):
            pytest.skip(f"{dev} is not a character device on this machine")
    assert main(["exact", SPARSE, "--out", "/dev/null"]) == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    # a write error (ENOSPC) is exit 2, one line naming the user's path; the device stays
    assert main(["exact", SPARSE, "--out", "/dev/full"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "/dev/full" in line and "No space left" in line and ".tmp" not in line
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_fifo_reader_gets_every_byte(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    assert main(["exact", SPARSE, "--out", str(fifo)]) == 0
    reader.join(30)
    d = json.loads(got[0])
    assert d["valid"] is True and len(d["path_m"]) >= 200
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_dash_writes_strict_json_to_stdout_alone(capsys):
    assert main(["exact", SPARSE, "--out", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["valid"] is True  # stdout holds the JSON alone
    assert "exact shortest path" in cap.err  # the summary line moved to stderr
    assert main(["avoid", "data/paper_experiment2.json", "--csv", "-", "--out", "-"]) == 2
    assert "both write to stdout" in one_line(capsys.readouterr().err)


def test_dash_through_a_pipe(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "toolkit.cli", "exact", SPARSE, "--out", "-"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and json.loads(r.stdout)["valid"] is True and "exact shortest path" in r.stderr


def test_sigterm_during_a_write_leaves_no_temp_file(tmp_path, monkeypatch, capsys):
    """The audit's hidden temp PNG: SIGTERM mid-write ends with exit 143 and no temp file."""
    real_fsync = os.fsync

    def fsync_then_term(fd):
        real_fsync(fd)
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(_io.os, "fsync", fsync_then_term)
    png = tmp_path / "p.png"
    code = main(["plan", SPARSE, "--pop", "4", "--iters", "2", "--plot", str(png)])
    assert code == 143 and one_line(capsys.readouterr().err) == "path-toolkit plan: terminated"
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL or callable(signal.getsignal(signal.SIGTERM))


def test_outputs_are_strict_json(tmp_path):
    text = _io.dumps_json({"a": float("nan"), "b": [float("inf"), 1.5], "c": np.float64("-inf"), "d": np.arange(2)})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": None, "d": [0, 1]}
    assert "NaN" not in text and "Infinity" not in text


# ----------------------------------------------------------------------------- input hardening

@pytest.mark.parametrize("text,needle", [
    ('{"name": "a", "name": "b"}', "name: duplicate key"),
    ('{"clearance": 1' + "0" * 400 + "}", "401-digit integer"),
    ("[" * 100000 + "]" * 100000, "nested deeper than 64"),
    ('{"clearance": NaN}', "NaN: not a finite number"),
    ('{"clearance": -Infinity}', "-Infinity: not a finite number"),
    ('{"clearance": 1e400}', "out of range"),
])
def test_strict_json_reading(write_json, capsys, text, needle):
    p = write_json(text)
    with pytest.raises(ScenarioError, match=needle):
        load_scenario(p)
    assert main(["exact", str(p)]) == 2
    assert needle in one_line(capsys.readouterr().err)


@pytest.mark.parametrize("change,needle", [
    ({"units": ["m"]}, "units: expected one of"),
    ({"bounds": {"x": [-1e308, 1e308], "y": [0, 10]}}, "bounds.x[0]: magnitude"),
    ({"bounds": {"x": [0, 1e300], "y": [0, 1e300]}, "goal": [9e299, 9e299]}, "bounds.x[1]: magnitude"),  # W3
    ({"bounds": {"x": [0, 2e6], "y": [0, 10]}}, "bounds.x: extent 2e+06 m exceeds"),
    ({"goal": [1, 1]}, "goal: 0 m from the start"),  # W4: refused, not a loop marked valid
    ({"robot": {"sample_time": 1e-9}}, "robot.sample_time: sample time 1e-09 s: 2.26e+10 profile rows"),
    ({"robot": {"sample_time": "0.2"}}, "robot.sample_time: expected a number"),
    ({"robot": {"wheel_radius": True}}, "robot.wheel_radius: expected a number"),
    ({"obstacles": [{"center": [3, 3], "radius": [1]}]}, "obstacles[0].radius: expected a number"),
    ({"obstacles": {"center": [3, 3]}}, "obstacles: expected a list"),
    ({"name": ["x"]}, "name: expected a non-empty string"),
    ({"moving_obstacles": [{"radius": 0.2, "track": [[0, 1, 1], [0, 2, 2]]}]}, "track[1][0]: times must increase"),
    ({"moving_obstacles": [{"radius": 0.2, "center": [1, 1], "speed": 1e300, "heading": 0}]}, "speed: magnitude"),
])
def test_scenario_fields(write_json, capsys, sparse, change, needle):
    p = write_json(dict(sparse, **change))
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert needle in str(info.value)
    for cmd in (["exact", str(p)], ["plan", str(p), "--pop", "4", "--iters", "2"]):
        assert main(cmd) == 2
        assert needle in one_line(capsys.readouterr().err)


def test_constructors_validate():
    with pytest.raises(InputError, match="wheel_radius_m: must be > 0"):
        Robot(wheel_radius_m=-1)
    with pytest.raises(InputError, match="sample_time_s: must be finite"):
        Robot(sample_time_s=float("nan"))
    with pytest.raises(InputError, match="radius_m"):
        Circle((0, 0), 0)
    with pytest.raises(InputError, match="center_m"):
        MovingObstacle(radius_m=0.2)
    with pytest.raises(InputError, match="speed_mps: must be >= 0"):
        MovingObstacle(radius_m=0.2, center_m=(0, 0), speed_mps=-1)
    with pytest.raises(InputError, match="goal_m\\[1\\]: must be finite"):
        Scenario("x", (0, 1, 0, 1), (0, 0), (1, float("inf")))
    with pytest.raises(InputError, match="bounds_m.x: min must be < max"):
        Scenario("x", (1, 0, 0, 1), (0, 0), (1, 1))
    with pytest.raises(InputError, match="obstacles\\[0\\]: expected a Circle"):
        Scenario("x", (0, 1, 0, 1), (0, 0), (1, 1), obstacles=((0.5, 0.5, 0.1),))
    sc = Scenario("x", (0, 10, 0, 10), np.array([1, 1]), [9, 9], obstacles=[Circle([5, 5], 1)])
    assert sc.start_m == (1.0, 1.0) and isinstance(sc.obstacles, tuple)  # normalised, still frozen


def test_plan_arguments_are_input_errors(sparse):
    from toolkit.planning import plan
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict(sparse)
    for args, kwargs, needle in [
        ((None,), {}, "scenario: expected a Scenario"),
        ((sc,), {"seed": -1}, "seed: must be >= 0"),
        ((sc,), {"seed": 1.5}, "seed: expected an integer"),
        ((sc, "sa"), {}, "algorithm: unknown 'sa'"),
        ((sc,), {"pop_size": 1}, "pop_size: must be >= 2"),
        ((sc,), {"max_iter": -1}, "max_iter: must be >= 0"),
        ((sc,), {"n_points": 0}, "n_points: must be >= 1"),
        ((sc,), {"beta": float("nan")}, "beta: must be finite"),
        ((sc,), {"formulation": "x"}, "formulation: expected one of"),
        ((sc.with_changes(goal_m=sc.start_m),), {}, "goal: 0 m from the start"),  # W4 in Python
        ((sc,), {"pop_size": 10**9}, "pop_size: a population of 1000000000 x 200 samples among 3 obstacles "
                                     "would need at least"),
    ]:
        with pytest.raises(InputError, match=needle.replace("(", "\\(").replace("[", "\\[")):
            plan(*args, **kwargs)


def test_certify_never_passes_a_nan():
    from toolkit.geometry import certify
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict(ONE)
    assert not certify(np.array([[1, 5], [np.nan, 5], [9, 5]]), sc).valid
    # finite coordinates whose squared distances overflow: a NaN distance, not a pass
    huge = np.array([[1, 5], [1e200, -1e200], [-1e200, 1e200], [9, 5]])
    cert = certify(huge, sc)
    assert not cert.valid and math.isnan(cert.min_clearance_m) and "not finite" in cert.reason


def test_profile_from_checks_the_fields(write_json, tmp_path, capsys):
    scen = write_json(ONE)
    bad = write_json({"path_m": [[1, 5], [9, 5]], "refined": {"refined": True, "valid": True}}, "r.json")
    assert main(["profile", str(scen), "--from", str(bad), "--csv", str(tmp_path / "p.csv")]) == 2
    assert "refined.path_m: missing" in one_line(capsys.readouterr().err)
    bad = write_json({"path_m": [[1, 5], ["9", 5]]}, "s.json")
    assert main(["profile", str(scen), "--from", str(bad), "--csv", str(tmp_path / "p.csv")]) == 2
    assert "path_m[1][0]: expected a number" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "p.csv").exists()


def test_make_profile_arguments_are_input_errors():
    from toolkit.profile import make_profile
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict(ONE)
    for path, scen, method in [([[1, 5]], sc, "toppra"), ([[1, 5], [np.nan, 5]], sc, "ruckig"),
                               ([[1, 5], [9, 5]], "one.json", "toppra"), ([[1, 5], [9, 5]], sc, "bezier")]:
        with pytest.raises(InputError):
            make_profile(path, scen, method)


def test_profile_csv_reader_rejects_non_finite(tmp_path):
    from toolkit.export import PROFILE_CSV_HEADER, read_profile_csv

    f = tmp_path / "p.csv"
    f.write_text(PROFILE_CSV_HEADER + "\n" + ",".join(["0"] * 10) + "\n" + ",".join(["0.2"] + ["nan"] * 9) + "\n")
    with pytest.raises(InputError, match="line 3: not a finite number"):
        read_profile_csv(f)


@pytest.mark.parametrize("argv", [
    ["profile", "{s}", "--csv", "{s}"],
    ["profile", "{s}", "--from", "{r}", "--csv", "{r}"],
    ["avoid", "{s}", "--out", "{s}"],
    ["exact", "{s}", "--out", "{s}"],
])
def test_an_output_never_overwrites_an_input(tmp_path, capsys, argv):
    scen = tmp_path / "s.json"
    scen.write_text((Path(__file__).resolve().parent.parent / SPARSE).read_text())
    res = tmp_path / "r.json"
    assert main(["exact", str(scen), "--out", str(res)]) == 0
    before = scen.read_bytes(), res.read_bytes()
    capsys.readouterr()
    assert main([a.format(s=scen, r=res) for a in argv]) == 2
    assert "would overwrite the input" in one_line(capsys.readouterr().err)
    assert (scen.read_bytes(), res.read_bytes()) == before


def test_closed_stdout_is_a_clean_exit_2_for_data_and_quiet_for_messages(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(root))
    for argv, code in ((["exact", SPARSE, "--out", "-"], 2), (["exact", SPARSE], 0)):
        r = subprocess.run([sys.executable, "-m", "toolkit", *argv], cwd=root, env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True, preexec_fn=lambda: os.close(1))
        assert r.returncode == code, r.stderr
        assert "Traceback" not in r.stderr and "internal error" not in r.stderr
        if code == 2:
            assert one_line(r.stderr) == "path-toolkit exact: --out -: standard output is closed; give a file"
