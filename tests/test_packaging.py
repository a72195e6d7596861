"""Install anywhere: bundled scenarios, the import surface, help texts, and a wheel installed outside the checkout."""
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import toolkit
from toolkit.bundled import BundledScenarioError, bundled_names, bundled_path, copy_bundled, resolve_scenario
from toolkit.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
DATA_FILES = sorted(p.name for p in (ROOT / "data").glob("*.json"))


# ----------------------------------------------------------------------------- bundled scenarios

def test_bundled_names_are_the_data_folder():
    assert bundled_names() == [n[:-5] for n in DATA_FILES]
    assert bundled_path("sparse_3").read_bytes() == (ROOT / "data" / "sparse_3.json").read_bytes()
    assert bundled_path("sparse_3.json") == bundled_path("sparse_3")


def test_existing_path_wins_over_a_bundled_name(tmp_path, monkeypatch):
    mine = tmp_path / "sparse_3"
    mine.write_text("{}")
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario("sparse_3") == Path("sparse_3")  # the user's own file
    assert resolve_scenario("paper_experiment1") == bundled_path("paper_experiment1")


def test_unknown_name_exit_2_names_it_and_lists_the_bundled(capsys):
    with pytest.raises(BundledScenarioError):
        bundled_path("paper_experiment9")
    assert main(["exact", "paper_experiment9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "paper_experiment9" in err[0]
    assert all(n[:-5] in err[0] for n in DATA_FILES)


def test_plan_by_bundled_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no data/ here
    out = tmp_path / "exact.json"
    assert main(["exact", "sparse_3", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["valid"] is True and d["scenario"] == json.loads((ROOT / "data" / "sparse_3.json").read_text())["name"]


def test_scenarios_lists_each_with_its_description(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == bundled_names()
    d = json.loads((ROOT / "data" / "sparse_3.json").read_text())
    line = next(ln for ln in lines if ln.startswith("sparse_3 "))
    assert d["description"].split(". ")[0] in line


def test_scenarios_copy_refuses_to_overwrite_unless_forced(tmp_path, capsys):
    dest = tmp_path / "mine"
    assert main(["scenarios", "--copy", str(dest)]) == 0
    out = capsys.readouterr().out
    assert sorted(p.name for p in dest.iterdir()) == DATA_FILES
    assert all(f"wrote {dest / n}" in out for n in DATA_FILES)
    (dest / "sparse_3.json").write_text("edited")
    assert main(["scenarios", "--copy", str(dest)]) == 2
    err = capsys.readouterr().err
    assert DATA_FILES[0] in err and "already exists" in err and "--force" in err
    assert (dest / "sparse_3.json").read_text() == "edited"  # nothing overwritten
    written = copy_bundled(dest, force=True)
    assert len(written) == len(DATA_FILES)
    assert (dest / "sparse_3.json").read_bytes() == (ROOT / "data" / "sparse_3.json").read_bytes()


# ----------------------------------------------------------------------------- import surface

def test_every_export_resolves_and_dir_lists_it():
    names = dir(toolkit)
    for name in toolkit.__all__:
        assert name in names
        assert getattr(toolkit, name) is not None, name
    with pytest.raises(AttributeError):
        toolkit.no_such_name  # noqa: B018


def _toolkit_imports(source: str) -> list[tuple[str, list[str]]]:
    """(module, names) of every ``from toolkit... import ...`` in ``source``."""
    found = []
    for m in re.finditer(r"^[ \t]*from (toolkit[\w.]*) import (?:\(([^)]*)\)|([\w, \t]+))", source, re.M):
        names = (m.group(2) or m.group(3)).replace("\n", ",").split(",")
        found.append((m.group(1), [n.split()[0] for n in names if n.strip()]))
    return found


@pytest.mark.parametrize("name", ["01_static_planning", "02_gradient_refinement", "03_wheel_profiles",
                                  "04_dynamic_avoidance"])
def test_notebooks_import_only_from_toolkit(name):
    nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
    code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    imports = _toolkit_imports(code)
    assert imports, "the notebook uses the toolkit"
    for module, names in imports:
        assert module == "toolkit", f"{name} imports from {module}"
        assert set(names) <= set(toolkit.__all__), set(names) - set(toolkit.__all__)


def test_exported_functions_are_not_shadowed_by_submodules():
    """W6: `from toolkit import study` must give the function even after every submodule
    has been imported (a submodule named like an export would replace it)."""
    code = ("import importlib, pkgutil, toolkit\n"
            "for m in pkgutil.iter_modules(toolkit.__path__):\n"
            "    if m.name != '__main__': importlib.import_module('toolkit.' + m.name)\n"
            "from toolkit import study, refine, plan, minimize\n"
            "assert all(callable(f) and not hasattr(f, '__path__') and type(f).__name__ == 'function'\n"
            "           for f in (study, refine, plan, minimize)), (study, refine)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_bench_and_readme_names_are_exported():
    sources = [p.read_text() for p in (ROOT / "bench").glob("*.py")]
    sources.append("\n".join(re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)))
    missing = {n for s in sources for _, names in _toolkit_imports(s) for n in names} - set(toolkit.__all__)
    assert not missing


# ----------------------------------------------------------------------------- help

def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return parser, action.choices


def test_top_help_lists_exit_codes_and_points_inside_the_repo():
    parser, _ = _subparsers()
    text = parser.format_help()
    for code, word in (("0", "valid"), ("1", "not valid"), ("2", "bad input"), ("3", "internal error"),
                       ("130", "interrupted")):
        assert re.search(rf"^\s+{code}\s+.*{word}", text, re.M), code
    assert "--debug" in text and "docs/formats.md" in text and "shared" not in text


def test_every_option_shows_its_default_and_every_command_ends_with_an_example():
    _, commands = _subparsers()
    assert {"plan", "exact", "profile", "avoid", "study", "demo", "scenarios"} <= set(commands)
    for name, sub in commands.items():
        text = sub.format_help()
        assert re.search(r"example:\n\s+path-toolkit " + name, text), name
        for action in sub._actions:
            if not action.option_strings or action.help == "show this help message and exit":
                continue
            assert action.help, (name, action.option_strings)
            shown = sub._get_formatter()._get_help_string(action)
            assert "default" in shown or "required" in shown, (name, action.option_strings, shown)


def test_version_is_the_package_version(capsys):
    assert main(["--version"]) == 0  # main() returns argparse's exit code
    assert capsys.readouterr().out.strip() == f"path-toolkit {toolkit.__version__}"
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(toolkit.__version__)}$", cff, re.M)


def test_readme_first_commands_and_ci_agree():
    lines = (ROOT / "README.md").read_text().splitlines()
    block = lines[lines.index("```bash") + 1:lines.index("```")]
    assert len(block) == 2
    install, test = block
    assert "pip install" in install and "path-toolkit demo" in install and "-e" not in install.split()
    ci = (ROOT / ".ci" / "run").read_text()
    extras = re.search(r'pip install "?\.(\[[\w,]+\])', install).group(1)
    assert re.search(rf'pip install[^\n]*\.{re.escape(extras)}', ci), "CI installs the way the README does"
    assert re.search(rf"^{re.escape(test)}$", ci, re.M), "CI runs the README's test command"
    assert "../shared" not in (ROOT / "README.md").read_text()


# ----------------------------------------------------------------------------- the wheel, installed elsewhere

def _copy_source(dest: Path) -> Path:
    """The files a build reads, in a fresh folder (no stale build/ from earlier builds)."""
    keep = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in ("toolkit", "data"):
        shutil.copytree(ROOT / name, dest / name, ignore=keep)
    for name in ("pyproject.toml", "README.md", "LICENSE", "MANIFEST.in", "CITATION.cff"):
        shutil.copy2(ROOT / name, dest / name)
    return dest


@pytest.fixture(scope="module")
def installed_wheel(tmp_path_factory):
    pytest.importorskip("setuptools")
    pytest.importorskip("wheel")
    base = tmp_path_factory.mktemp("wheel")
    src = _copy_source(base / "src")
    dist, target = base / "dist", base / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(dist), str(src)], check=True, capture_output=True, text=True, timeout=300)
    (whl,) = dist.glob("*.whl")
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(whl)],
                   check=True, capture_output=True, text=True, timeout=300)
    return whl, target


def _run_installed(target: Path, cwd: Path, *args: str):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(target), MPLBACKEND="Agg")  # the installed copy wins over any editable install
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_wheel_holds_the_package_data_and_typing_marker(installed_wheel):
    whl, _ = installed_wheel
    names = set(zipfile.ZipFile(whl).namelist())
    assert "toolkit/py.typed" in names
    assert {f"toolkit/data/{n}" for n in DATA_FILES} <= names
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "toolkit").rglob("*.py")}
    assert modules <= names, modules - names  # a new subpackage must not be left out
    assert any(n.endswith("LICENSE") for n in names)
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "path-toolkit = toolkit.cli:main" in zipfile.ZipFile(whl).read(entry).decode()


def test_installed_wheel_runs_from_anywhere(installed_wheel, tmp_path):
    _, target = installed_wheel
    r = _run_installed(target, tmp_path, "-c", "import toolkit; print(toolkit.__file__)")
    assert Path(r.stdout.strip()).is_relative_to(target), r.stdout + r.stderr  # not the checkout's copy

    r = _run_installed(target, tmp_path, "-m", "toolkit", "--version")
    assert r.returncode == 0 and r.stdout.strip() == f"path-toolkit {toolkit.__version__}", r.stderr

    r = _run_installed(target, tmp_path, "-m", "toolkit", "plan", "paper_experiment1", "--out", "-")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # stdout is the JSON alone
    assert d["valid"] is True and d["scenario"] == "paper-experiment-1" and len(d["path_m"]) >= 200

    r = _run_installed(target, tmp_path, "-m", "toolkit", "demo", "--out", "X")
    assert r.returncode == 0, r.stderr
    for name in ("paths.png", "convergence.png", "exact.json", "profile_toppra.csv", "avoid_auto.json",
                 "map_paths.png", "map_profile_toppra.csv"):
        assert (tmp_path / "X" / name).stat().st_size > 100, name
    assert not (tmp_path / "data").exists()
