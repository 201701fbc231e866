"""The command lines a newcomer meets: --help texts, suggestions for a mistyped scenario
name, the sweep without its extra, and what an installed copy (pip install .) carries: the
package data (models/, scenarios/) and the console script."""

import importlib
import importlib.resources
import pathlib
import subprocess
import sys

import pytest

try:
    import tomllib
except ImportError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

from scripts import reach_study, sweep

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _help(script):
    return subprocess.run([sys.executable, f"scripts/{script}", "--help"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout


def _option_help(text, flag):
    """The help text of one option (its lines up to the next option, on one line)."""
    block = text.split("\n  " + flag, 1)[1]
    return " ".join(block.split("\n  --", 1)[0].split())


def test_sweep_help_shows_defaults_and_explains_out():
    text = _help("sweep.py")
    assert "default: paper_position_only" in _option_help(text, "--scenario")
    out = _option_help(text, "--out")
    assert "sweep.csv" in out and "default: results/sweep/" in out


def test_reach_study_help_explains_out_and_workers():
    text = _help("reach_study.py")
    assert "reach.json" in _option_help(text, "--out")
    assert "parallel" in _option_help(text, "--workers")
    assert "default: paper_position_only" in _option_help(text, "--scenario")


def test_sweep_without_dask_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    monkeypatch.setitem(sys.modules, "distributed", None)
    status = sweep.main(["--n", "1", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("error: ") and 'pip install -e ".[sweep]"' in err
    assert "Traceback" not in err and not (tmp_path / "s").exists()


def test_sweep_script_without_dask_exits_2_without_a_traceback(tmp_path):
    code = ("import sys, runpy; sys.modules['dask'] = None; sys.modules['distributed'] = None; "
            f"sys.argv = ['sweep.py', '--out', {str(tmp_path / 's')!r}]; "
            "runpy.run_path('scripts/sweep.py', run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and ".[sweep]" in proc.stderr


@pytest.mark.parametrize("main", [sweep.main, reach_study.main], ids=["sweep", "reach_study"])
def test_unknown_scenario_suggests_the_closest(main, capsys, tmp_path):
    status = main(["--scenario", "paper_positon_only", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and "did you mean 'paper_position_only'?" in err, err
    assert not (tmp_path / "o").exists()


# What `pip install .` ships (a full non-editable install is too slow for the suite; README
# "What a run produces", "Installed (not editable)", shows the commands).

def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_models_and_scenarios_resolve_through_the_package_api():
    from diagrams.world.plant import GRASP_MODELS, MODELS
    from diagrams.scenario.fields import SCENARIOS_DIR, SCENARIOS_FILE, shipped_scenario_files

    models = importlib.resources.files("models")
    assert MODELS == pathlib.Path(str(models))
    for grasp in GRASP_MODELS.values():
        for name in (grasp.robot_file, grasp.object_file):
            assert models.joinpath(name).is_file(), name
    scenarios = importlib.resources.files("scenarios")
    assert SCENARIOS_DIR == pathlib.Path(str(scenarios))
    assert scenarios.joinpath("paper.yaml").is_file() and SCENARIOS_FILE.name == "paper.yaml"
    assert len(shipped_scenario_files()) >= 2


def test_the_package_data_is_declared():
    """Every file the code loads from models/ and scenarios/ matches a package-data pattern
    of a package that setuptools installs, and every Python package is installed."""
    import fnmatch

    import setuptools

    tool = _pyproject()["tool"]["setuptools"]
    found = set(setuptools.find_packages(str(ROOT), include=tool["packages"]["find"]["include"]))
    for pkg in ["systems", "systems.math", "systems.multibody", "diagrams", "models",
                "scenarios"]:
        assert pkg in found, pkg
    # Every package of the repository's source trees is shipped (a new subpackage too).
    for init in list((ROOT / "systems").rglob("__init__.py")) + list(
            (ROOT / "diagrams").rglob("__init__.py")):
        pkg = ".".join(init.parent.relative_to(ROOT).parts)
        assert pkg in found, pkg
    data = tool["package-data"]
    for pkg, suffix in [("models", ".sdf"), ("scenarios", ".yaml")]:
        files = [p.name for p in (ROOT / pkg).iterdir() if p.suffix == suffix]
        assert files
        for f in files:
            assert any(fnmatch.fnmatch(f, pat) for pat in data[pkg]), (pkg, f)


def test_the_console_script_is_declared_and_resolves():
    scripts = _pyproject()["project"]["scripts"]
    module, func = scripts["object-impedance-run"].split(":")
    assert callable(getattr(importlib.import_module(module), func))


def test_the_cli_defaults_out_to_results_in_the_current_folder():
    from diagrams.apps import cli

    assert cli.parse_args([]).out == "results"
    from scripts import run_experiment

    assert pathlib.Path(run_experiment.parse_args([]).out) == ROOT / "results"


def test_the_paper_line_under_full_pose_says_why_ours_differ():
    from diagrams.apps.report import PAPER

    line = PAPER["paper_full_pose"]
    assert "\n" not in line and "Fig. 2" in line and "30 / -10" in line
    docs = {name: (ROOT / "docs" / name).read_text() for name in ["reproduction.md", "robots.md"]}
    assert "## Faithful where it can be" in docs["reproduction.md"]
    assert "## The robot (Fig. 2 is missing from the paper)" in docs["robots.md"]


def test_comments_cite_what_a_reader_can_open():
    """No citation of notes outside the repository (READING-NOTES, STYLE patterns) or of
    bare issue numbers: cite a README section or a file, or say it in place."""
    import re

    bad = re.compile(r"READING-NOTES|STYLE pattern|(?<!Drake )\bissues? \d+|\(issue \d+", re.I)
    files = [ROOT / "README.md"] + [p for d in ["systems", "diagrams", "scripts", "tests",
                                                "scenarios", "models", "docs"]
                                    for p in (ROOT / d).rglob("*")
                                    if p.suffix in {".py", ".yaml", ".sdf", ".md"}
                                    and p != pathlib.Path(__file__).resolve()]
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()}" for p in files
            for n, line in enumerate(p.read_text().splitlines(), 1) if bad.search(line)]
    assert not hits, "\n".join(hits)
