"""bench/power.py's persistence: the rows file, --resume, interleaved chunks, the balanced prefix.

Tiny runs (a 6 x 3 optimizer budget) on an in-process Dask client; no timing asserts.
"""
from __future__ import annotations

import gzip
import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = str(ROOT / "data" / "paper_experiment1.json")
TINY = {"pop_size": 6, "max_iter": 3}


def _load_bench():
    spec = importlib.util.spec_from_file_location("power_bench", ROOT / "bench" / "power.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


power = _load_bench()


def _row(algorithm, seed, ratio=1.01, optimal=True):
    return {"algorithm": algorithm, "seed": seed, "valid": True, "ratio": ratio, "optimal_class": optimal}


def test_chunks_are_interleaved_in_seed_order_and_skip_done_pairs():
    done = {("fa", 1), ("fa", 2), ("ga", 3)}
    tasks = power.chunk_plan(5, 2, done)
    # block 1-2: fa done; block 3-4: ga has only 4 left; block 5 alone
    expected = [(a, [1, 2]) for a in ("ga", "mcpso", "hfamcpso", "hgamcpso")]
    expected += [("fa", [3, 4]), ("ga", [4]), ("mcpso", [3, 4]), ("hfamcpso", [3, 4]), ("hgamcpso", [3, 4])]
    expected += [(a, [5]) for a in ("fa", "ga", "mcpso", "hfamcpso", "hgamcpso")]
    assert tasks == expected
    assert power.chunk_plan(3, 10, {(a, s) for a in power.ALGORITHMS for s in (1, 2, 3)}) == []


def test_balanced_prefix_uses_seeds_every_algorithm_finished():
    rows = [_row(a, s) for a in power.ALGORITHMS for s in (1, 2, 3)]
    rows += [_row("fa", 4), _row("fa", 5), _row("ga", 5)]  # ahead of the others; seed 4 of ga missing
    n, by_alg = power.balanced_prefix(rows)
    assert n == 3
    assert all([r["seed"] for r in by_alg[a]] == [1, 2, 3] for a in power.ALGORITHMS)
    assert power.balanced_prefix(rows, n_max=2)[0] == 2
    assert power.balanced_prefix([r for r in rows if not (r["algorithm"] == "mcpso" and r["seed"] == 1)])[0] == 0


def test_analysis_of_a_balanced_prefix(capsys):
    rows = [_row(a, s, ratio=1.0 + 0.001 * s + 0.0001 * i, optimal=(s % 3 != 0))
            for i, a in enumerate(power.ALGORITHMS) for s in range(1, 31)]
    rows += [_row("fa", 31, ratio=5.0)]  # not finished by the others: must not enter the tables
    n = power.analyse(rows, None, resamples=50)
    out = capsys.readouterr().out
    assert n == 30
    assert "seeds 1-30 finished by all 5 algorithms" in out
    assert "per algorithm, n = 30" in out and "hybrid - parent at n = 30" in out
    fa_line = next(line for line in out.splitlines() if line.startswith("fa "))
    # fa's valid count is 30 (seed 31 excluded), its median ratio 1.0155 (seeds 1-30)
    assert fa_line.split()[1] == "30"
    assert "1.0155" in fa_line


def test_rows_file_ignores_an_unfinished_last_line_and_repeats(tmp_path):
    path = tmp_path / "rows.jsonl"
    header = power.settings_header(SCENARIO, **TINY)
    lines = [json.dumps(header), json.dumps(_row("fa", 1, ratio=1.5)), json.dumps(_row("fa", 1, ratio=9.0)),
             json.dumps({**_row("ga", 1), "valid": False, "ratio": None})]
    path.write_text("\n".join(lines) + "\n" + '{"algorithm": "mcpso", "se')
    got_header, rows = power.read_rows(path)
    assert got_header == header
    assert [(r["algorithm"], r["seed"], r["ratio"]) for r in rows] == [("fa", 1, 1.5), ("ga", 1, math.inf)]
    archived = tmp_path / "rows.jsonl.gz"
    archived.write_bytes(gzip.compress(path.read_bytes()))
    assert power.read_rows(archived) == (header, rows)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    c = distributed.Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=":0")
    yield c
    c.close()


def _pairs(rows):
    return sorted((r["algorithm"], r["seed"]) for r in rows)


def test_resume_skips_finished_pairs_and_completes_the_rest(tmp_path, client):
    path = tmp_path / "rows.jsonl"
    power.run_study(client, SCENARIO, 2, path, chunk=2, resume=False, in_flight=2, **TINY)
    _, first = power.read_rows(path)
    assert _pairs(first) == sorted((a, s) for a in power.ALGORITHMS for s in (1, 2))

    # Mark one finished row (a recomputation would overwrite the marker's value) and leave a
    # line half-written, as a killed run does.
    lines = path.read_text().splitlines()
    marked = json.loads(lines[1])
    marked["ratio"] = 123.0
    lines[1] = json.dumps(marked)
    path.write_text("\n".join(lines) + "\n" + '{"algorithm": "fa", "seed": 3, "va')

    with pytest.raises(SystemExit):  # an existing file is not overwritten without --resume
        power.run_study(client, SCENARIO, 3, path, chunk=2, resume=False, in_flight=2, **TINY)
    with pytest.raises(SystemExit):  # nor continued with other settings
        power.run_study(client, SCENARIO, 3, path, chunk=2, resume=True, in_flight=2, pop_size=7, max_iter=3)

    power.run_study(client, SCENARIO, 3, path, chunk=2, resume=True, in_flight=2, **TINY)
    text = path.read_text()
    assert text.endswith("\n") and all(json.loads(line) for line in text.splitlines())  # no torn line
    _, rows = power.read_rows(path)
    assert len(text.splitlines()) == 1 + 15  # header + each (algorithm, seed) pair once
    assert _pairs(rows) == sorted((a, s) for a in power.ALGORITHMS for s in (1, 2, 3))
    kept = next(r for r in rows if (r["algorithm"], r["seed"]) == (marked["algorithm"], marked["seed"]))
    assert kept["ratio"] == 123.0

    # The resumed runs are the runs a fresh call makes (seeded, repeatable).
    fresh = power.run_chunk(SCENARIO, "hgamcpso", [3], **TINY)[0]
    resumed = next(r for r in rows if (r["algorithm"], r["seed"]) == ("hgamcpso", 3))
    assert resumed["optimal_class"] == fresh["optimal_class"]
    assert resumed["ratio"] == (math.inf if fresh["ratio"] is None else fresh["ratio"])
