import csv
from concurrent.futures import ThreadPoolExecutor

import pytest

from toolkit.cli import main
from toolkit.scenario import load_scenario
from toolkit.studies import STUDY_COLUMNS, study, write_study_csv

SMALL = dict(pop_size=12, max_iter=10)
TIMING = {"wall_time_s", "refine_time_s"}


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def scenarios():
    from pathlib import Path

    data = Path(__file__).resolve().parent.parent / "data"
    return [load_scenario(data / "sparse_3.json"), load_scenario(data / "paper_experiment1.json")]


def test_rows_in_task_order_and_identical_across_executors(scenarios):
    seen = []
    serial = study(scenarios, ["pso", "ga"], [0, 1], executor=ThreadPoolExecutor(1),
                   progress=lambda d, n, r: seen.append((d, n)), **SMALL)
    pooled = study(scenarios, ["pso", "ga"], [0, 1], workers=2, progress=False, **SMALL)
    assert [(r["scenario"], r["algorithm"], r["seed"]) for r in serial] == [
        (s.name, a, k) for s in scenarios for a in ("pso", "ga") for k in (0, 1)]
    assert _strip(serial) == _strip(pooled)
    assert seen[-1] == (8, 8) and len(seen) == 8
    assert all(set(r) == set(STUDY_COLUMNS) for r in serial)


def test_refine_and_exact_columns(scenarios):
    rows = study(scenarios[:1], ["hgamcpso"], [0], executor=ThreadPoolExecutor(1), progress=False,
                 refine=True, exact=True, pop_size=20, max_iter=30)
    r = rows[0]
    assert r["valid"] and r["refined_valid"]
    assert r["exact_length_m"] <= r["refined_length_m"] <= r["length_m"] + 1e-9
    assert r["ratio_to_exact"] == pytest.approx(r["length_m"] / r["exact_length_m"])
    assert r["optimal_class"] == (r["refined_length_m"] <= r["exact_length_m"] * 1.001)


def test_dask_executor_gives_the_same_rows(scenarios):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        rows = study(scenarios[:1], ["mcpso"], [0, 1], executor=client.get_executor(), progress=False, **SMALL)
    local = study(scenarios[:1], ["mcpso"], [0, 1], executor=ThreadPoolExecutor(1), progress=False, **SMALL)
    assert _strip(rows) == _strip(local)


def test_csv_and_cli(tmp_path, scenarios, capsys):
    out = tmp_path / "study.csv"
    code = main(["study", "data/sparse_3.json", "--algorithms", "pso", "fa", "--seeds", "2", "--workers", "1",
                 "--pop", "12", "--iters", "10", "--out", str(out)])
    assert code == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 4 and list(rows[0]) == STUDY_COLUMNS
    assert all(r["valid"] == "True" for r in rows)
    assert "runs done" in capsys.readouterr().err
    with pytest.raises(ValueError, match="algorithms"):
        study(scenarios, ["sa"], [0])


def test_write_csv_roundtrips_floats(tmp_path):
    row = {c: "" for c in STUDY_COLUMNS}
    row.update(scenario="s", algorithm="pso", seed=0, length_m=6.123456789012345, valid=True)
    write_study_csv([row], tmp_path / "x.csv")
    back = next(csv.DictReader((tmp_path / "x.csv").open()))
    assert float(back["length_m"]) == 6.123456789012345


# ----------------------------------------------------------------------------- long studies
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from toolkit.errors import InputError
from toolkit.studies import StudyInterrupted, format_summary, read_study_csv, summarize

ROOT = Path(__file__).resolve().parent.parent
THREE = [str(ROOT / "data" / f) for f in ("sparse_3.json", "paper_experiment1.json", "cluttered_28.json")]
#: a CLI study long enough to be interrupted after a few rows (36 runs of ~0.2 s on 2 workers)
CLI_STUDY = ["study", *THREE, "--algorithms", "pso", "hgamcpso", "--seeds", "6", "--pop", "50", "--iters", "100"]


def _csv_rows(path):
    """The rows of a CSV file (strings) without the wall-time columns."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(open(path))]


def _n_rows(path) -> int:
    try:
        return sum(1 for _ in open(path)) - 1
    except FileNotFoundError:
        return -1


def _alive(pids) -> list[int]:
    """The pids among ``pids`` that still run (a zombie waiting for its reaper counts as dead)."""
    out = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            continue
        if state != "Z":
            out.append(pid)
    return out


def _children(pid) -> list[int]:
    """Direct children of ``pid``, read from /proc (Linux)."""
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(d.name))
            except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
                pass
    return kids


def _start_cli(args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "toolkit.cli", *args], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def _wait_rows(path, n, proc, timeout_s=120.0):
    t0 = time.monotonic()
    while _n_rows(path) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout_s, "the study wrote no rows"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The reference: CLI_STUDY run to the end without interruption."""
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    assert main([*CLI_STUDY, "--workers", "2", "-q", "--out", str(out)]) == 0
    return _csv_rows(out)


linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


@linux_only
def test_ctrl_c_keeps_rows_and_resume_ends_with_the_uninterrupted_rows(tmp_path, uninterrupted):
    out = tmp_path / "s.csv"
    proc = _start_cli([*CLI_STUDY, "--workers", "2", "--out", str(out)], start_new_session=True)
    _wait_rows(out, 3, proc)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    lines = [ln for ln in err.splitlines() if "runs done" not in ln]
    assert len(lines) == 1 and "interrupted" in lines[0] and "--resume" in lines[0], err
    kept = _csv_rows(out)
    assert 3 <= len(kept) < len(uninterrupted)
    assert all(r in uninterrupted for r in kept)  # finished rows, whole and right
    assert main([*CLI_STUDY, "--workers", "2", "-q", "--resume", "--out", str(out)]) == 0
    assert _csv_rows(out) == uninterrupted  # same rows, same (task) order


@linux_only
def test_sigterm_keeps_rows_and_leaves_no_process(tmp_path):
    out = tmp_path / "s.csv"
    proc = _start_cli([*CLI_STUDY, "--workers", "2", "--out", str(out)])
    _wait_rows(out, 2, proc)
    workers = _children(proc.pid)
    assert len(workers) == 2
    proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert [ln for ln in err.splitlines() if "runs done" not in ln][0].startswith("path-toolkit study: terminated")
    assert _n_rows(out) >= 2
    deadline = time.monotonic() + 5.0
    while _alive(workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _alive(workers) == []


@linux_only
def test_workers_die_with_a_killed_parent(tmp_path):
    # runs of a minute or more each: a worker that outlived its parent would still be running
    out = tmp_path / "s.csv"
    proc = _start_cli(["study", THREE[2], "--algorithms", "hgamcpso", "--seeds", "2", "--pop", "300", "--iters",
                       "3000", "--workers", "2", "--out", str(out)])
    _wait_rows(out, 0, proc)  # the header: the pool starts next
    deadline = time.monotonic() + 60.0
    while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # inside their runs
    workers = _children(proc.pid)
    assert len(workers) == 2 and _n_rows(out) == 0
    proc.kill()  # SIGKILL: no handler runs, the workers must notice on their own
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 5.0
    while _alive(workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _alive(workers) == []


@linux_only
def test_a_killed_worker_is_one_line_and_the_rows_are_kept(tmp_path, uninterrupted):
    out = tmp_path / "s.csv"
    proc = _start_cli([*CLI_STUDY, "--workers", "2", "--out", str(out)])
    _wait_rows(out, 2, proc)
    workers = _children(proc.pid)
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    lines = [ln for ln in err.splitlines() if "runs done" not in ln]
    assert len(lines) == 1 and "worker process died" in lines[0] and "Traceback" not in err, err
    kept = _csv_rows(out)
    assert len(kept) >= 2 and all(r in uninterrupted for r in kept)
    deadline = time.monotonic() + 5.0
    while _alive(workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _alive(workers) == []


def test_interrupted_library_study_resumes_to_the_same_rows(tmp_path, scenarios):
    out = tmp_path / "s.csv"
    full = study(scenarios, ["pso", "ga"], [0, 1, 2], workers=2, progress=False, **SMALL)

    def stop_after_three(done, total, row):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted) as info:
        study(scenarios, ["pso", "ga"], [0, 1, 2], workers=2, progress=stop_after_three, out=out, **SMALL)
    assert info.value.rows_kept == 3 and _n_rows(out) == 3
    seen = []
    rows = study(scenarios, ["pso", "ga"], [0, 1, 2], workers=2, out=out, resume=True,
                 progress=lambda d, n, r: seen.append(n), **SMALL)
    assert seen and seen[-1] == 12 - 3  # only the missing runs ran
    assert _strip(rows) == _strip(full)
    assert _strip(read_study_csv(out)) == _strip(full)  # the file, in task order, parses back bit for bit


def test_resume_drops_a_partial_line_and_keeps_foreign_rows(tmp_path, scenarios):
    out = tmp_path / "s.csv"
    study(scenarios[:1], ["pso"], [0, 1], executor=ThreadPoolExecutor(1), progress=False, out=out, **SMALL)
    with open(out, "a") as fh:
        fh.write("sparse-3,pso,7,12,10,,4,pen")  # a crash mid-write
    rows = study(scenarios[:1], ["pso"], [0, 1, 2], executor=ThreadPoolExecutor(1), progress=False, out=out,
                 resume=True, pop_size=12, max_iter=10)
    assert [r["seed"] for r in rows] == [0, 1, 2] and _n_rows(out) == 3
    # a different budget is a different task: the old rows stay, after the new ones
    study(scenarios[:1], ["pso"], [0], executor=ThreadPoolExecutor(1), progress=False, out=out, resume=True,
          pop_size=13, max_iter=10)
    back = read_study_csv(out)
    assert [(r["pop_size"], r["seed"]) for r in back] == [(13, 0), (12, 0), (12, 1), (12, 2)]


def test_resume_refuses_a_file_with_other_columns(tmp_path, scenarios):
    out = tmp_path / "s.csv"
    out.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="columns"):
        study(scenarios[:1], ["pso"], [0], executor=ThreadPoolExecutor(1), progress=False, out=out, resume=True,
              **SMALL)
    assert out.read_text() == "a,b\n1,2\n"


def test_workers_are_capped_at_tasks_and_cpus(scenarios):
    counts = []
    study(scenarios[:1], ["pso"], [0, 1], workers=1000, progress=lambda d, n, r: counts.append(
        len(multiprocessing.active_children())), **SMALL)
    assert 1 <= max(counts) <= min(2, os.cpu_count())


@pytest.mark.parametrize("kwargs, name", [
    (dict(workers=0), "workers"), (dict(workers=2.5), "workers"), (dict(seeds=[]), "seeds"),
    (dict(seeds=[-1]), "seeds"), (dict(seeds=[0, 0]), "seeds"), (dict(seeds=[0.5]), "seeds"),
    (dict(pop_size=1), "pop_size"), (dict(max_iter=0), "max_iter"), (dict(n_points=0), "n_points"),
    (dict(max_evaluations=0), "max_evaluations"), (dict(formulation="best"), "formulation"),
    (dict(algorithms=[]), "algorithms"), (dict(algorithms=["sa"]), "algorithms"),
    (dict(beta=float("nan")), "beta"), (dict(init="random"), "init"), (dict(w_maxx=1.0), "w_maxx"),
    (dict(chaos="random", algorithms=["pso"]), "chaos"), (dict(callback=print), "callback"),
    (dict(refine="yes"), "refine"), (dict(exact=1), "exact"), (dict(resume=True), "resume"),
    (dict(progress="bar"), "progress"), (dict(executor=object()), "executor"), (dict(scenarios=[]), "scenarios"),
])
def test_study_validates_its_arguments(kwargs, name, scenarios):
    kw = {"scenarios": scenarios[:1], "algorithms": ["pso"], "seeds": [0], **kwargs}
    with pytest.raises(InputError, match=name):
        study(kw.pop("scenarios"), kw.pop("algorithms"), kw.pop("seeds"), **kw)


def test_scenarios_must_have_distinct_names(scenarios):
    with pytest.raises(InputError, match="scenarios: two share the name"):
        study([scenarios[0], scenarios[0]], ["pso"], [0], progress=False)


def test_summary_table():
    rows = [dict(scenario="a", algorithm="pso", valid=v, length_m=l, ratio_to_exact=q, refined_valid="",
                 refined_length_m="") for v, l, q in [(True, 6.0, 1.2), (True, 8.0, 1.6), (False, 1.0, ""),
                                                     (True, 7.0, 1.4)]]
    rows.append(dict(scenario="b", algorithm="pso", valid=False, length_m=3.0, ratio_to_exact="",
                     refined_valid="", refined_length_m=""))
    a, b = summarize(rows)
    assert (a["runs"], a["valid_pct"], a["median_length_m"], a["median_ratio_to_exact"]) == (4, 75.0, 7.0, 1.4)
    assert (b["runs"], b["valid_pct"], b["median_length_m"], b["median_ratio_to_exact"]) == (1, 0.0, None, None)
    text = format_summary([a, b]).splitlines()
    assert text[0].split()[:3] == ["scenario", "algorithm", "runs"]
    assert text[1].split() == ["a", "pso", "4", "75", "7.0000", "1.4000"]


def test_cli_seed_start_summary_and_quiet(tmp_path, capsys):
    out = tmp_path / "s.csv"
    code = main(["study", "data/sparse_3.json", "--algorithms", "pso", "--seeds", "2", "--seed-start", "5",
                 "--workers", "1", "--pop", "12", "--iters", "10", "--exact", "--out", str(out), "-q"])
    assert code == 0
    rows = read_study_csv(out)
    assert [r["seed"] for r in rows] == [5, 6]
    cap = capsys.readouterr()
    assert "runs done" not in cap.err  # -q after the subcommand
    summary = [ln for ln in cap.out.splitlines() if ln.startswith("sparse-3")][0].split()
    lengths = sorted(r["length_m"] for r in rows)
    assert summary[:4] == ["sparse-3", "pso", "2", "100"]
    assert float(summary[4]) == pytest.approx(np.median(lengths), abs=1e-4)
    assert float(summary[5]) == pytest.approx(np.median(lengths) / rows[0]["exact_length_m"], abs=1e-4)
    assert main(["-q", "study", "data/sparse_3.json", "--algorithms", "pso", "--seeds", "1", "--workers", "1",
                 "--pop", "12", "--iters", "10", "--out", str(tmp_path / "q.csv")]) == 0
    assert "runs done" not in capsys.readouterr().err  # -q before the subcommand
    assert main(["-v", "study", "data/sparse_3.json", "--algorithms", "pso", "--seeds", "1", "--workers", "1",
                 "--pop", "12", "--iters", "10", "--out", str(tmp_path / "v.csv")]) == 0
    assert "runs done" in capsys.readouterr().err


def test_an_existing_study_csv_is_never_overwritten_without_resume(tmp_path, capsys):
    out = tmp_path / "s.csv"
    argv = ["study", "data/sparse_3.json", "--algorithms", "pso", "--seeds", "1", "--workers", "1",
            "--pop", "12", "--iters", "10", "--out", str(out), "-q"]
    assert main(argv) == 0
    before = out.read_bytes()
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0] and str(out) in err[0]
    assert out.read_bytes() == before


def test_rows_record_scenario_hash_and_version(scenarios):
    from toolkit import __version__
    from toolkit.provenance import scenario_sha256

    rows = study(scenarios, ["pso"], [0], executor=ThreadPoolExecutor(1), progress=False, **SMALL)
    assert [r["scenario_sha256"] for r in rows] == [scenario_sha256(s) for s in scenarios]
    assert rows[0]["scenario_sha256"] != rows[1]["scenario_sha256"]
    assert {r["toolkit_version"] for r in rows} == {__version__}


def test_progress_is_a_bar_with_rate_and_eta_on_a_terminal(monkeypatch, scenarios):
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    study(scenarios[:1], ["pso"], [0, 1, 2], executor=ThreadPoolExecutor(1), progress=True, **SMALL)
    text = term.getvalue()
    assert "3/3" in text and "run/s" in text and "<" in text  # tqdm's count, rate and ETA (elapsed<left)


def test_csv_to_stdout_streams_the_rows(capsys):
    assert main(["study", "data/sparse_3.json", "--algorithms", "pso", "--seeds", "2", "--workers", "1", "--pop",
                 "12", "--iters", "10", "--out", "-", "-q"]) == 0
    cap = capsys.readouterr()
    lines = cap.out.splitlines()
    assert lines[0].split(",") == STUDY_COLUMNS and len(lines) == 3
    assert "median length_m" in cap.err  # the summary goes to stderr when the CSV is on stdout


WATCHDOG_ONLY = """
import multiprocessing as mp, os, sys, time
sys.path.insert(0, {root!r})
import toolkit.studies as st

def child():
    sys.platform = "darwin"  # no prctl: only the watchdog thread can notice the parent's death
    st._worker_init()
    time.sleep(60)

if __name__ == "__main__":
    p = mp.get_context("fork").Process(target=child)
    p.start()
    time.sleep(0.5)
    print(p.pid, flush=True)
    os._exit(0)  # die without reaping or killing the child
"""


@linux_only
def test_watchdog_alone_ends_a_worker_whose_parent_died(tmp_path):
    script = tmp_path / "orphan.py"
    script.write_text(WATCHDOG_ONLY.format(root=str(ROOT)))
    pid_file = tmp_path / "pid.txt"
    with open(pid_file, "w") as fh:  # not a pipe: run() would wait for the orphan to close it
        subprocess.run([sys.executable, str(script)], stdout=fh, stderr=subprocess.DEVNULL, timeout=60)
    child = int(pid_file.read_text().split()[0])
    assert _alive([child])  # the parent is gone, the child not yet
    deadline = time.monotonic() + 5.0
    while _alive([child]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _alive([child]) == []
