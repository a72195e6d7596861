"""Execute every notebook in notebooks/ with small settings (PATH_TOOLKIT_SMALL=1), and its checks."""
import os
import re
from pathlib import Path

import pytest
from pending import NOTEBOOK_PENDING

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
MARKER = "NOTEBOOK CHECKS PASSED"
# notebooks not yet given a last cell of checks (none now)
NOT_CONVERTED: set[str] = set()


def _stream_text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    monkeypatch.setenv("PATH_TOOLKIT_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # this checkout's toolkit, whatever is installed; the notebooks find their data through it
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    nb = nbformat.read(path, as_version=4)
    # run in a scratch folder: what a notebook writes lands there, not in the repository
    cwd = path.parent if path.name in NOT_CONVERTED else tmp_path
    from nbclient.exceptions import CellExecutionError

    try:
        NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    except CellExecutionError as exc:
        pending = NOTEBOOK_PENDING.get(path.name)
        plain = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))  # the traceback is ANSI-coloured
        if pending and f"AssertionError: {pending}" in plain:
            pytest.xfail(f"{path.name}: pending check: {pending}")
        raise
    code = [c for c in nb.cells if c.cell_type == "code"]
    if path.name in NOT_CONVERTED:
        assert all(c.get("execution_count") for c in code)
        return
    # the last cell is the notebook's checks, and all of them ran to the end
    assert MARKER in _stream_text(code[-1]), "the last cell did not finish its checks"
    assert all(MARKER not in _stream_text(c) for c in code[:-1])
