"""The console scripts (pyproject's ``[project.scripts]``): each resolves to ``agents.commands.<module>:main``, its
checkout form ``scripts/<module>.py`` runs that same ``main``, its ``--help`` names the console script, and an
installed one runs with exit status 0."""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def _module(target: str) -> str:
    module, _, attribute = target.partition(":")
    assert attribute == "main", target
    return module


def test_every_command_is_a_console_script_named_after_its_module():
    modules = sorted(p.stem for p in (ROOT / "agents" / "commands").glob("*.py") if p.stem != "__init__")
    assert sorted(_module(t).removeprefix("agents.commands.") for t in SCRIPTS.values()) == modules
    for name, target in SCRIPTS.items():
        assert name == "sph4-" + _module(target).rpartition(".")[2].replace("_", "-")


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_the_entry_point_is_installed_and_loads_the_commands_main(name, capsys):
    installed = {ep.name: ep for ep in importlib.metadata.entry_points(group="console_scripts")}
    assert name in installed, f"{name} is not installed: pip install -e . again"
    assert installed[name].value == SCRIPTS[name]
    main = installed[name].load()
    module = importlib.import_module(_module(SCRIPTS[name]))
    assert callable(main) and main is module.main
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: {name} ")


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_the_checkout_script_is_a_shim_over_the_same_main(name):
    module = _module(SCRIPTS[name])
    path = ROOT / "scripts" / f"{module.rpartition('.')[2]}.py"
    assert path.is_file(), path
    spec = importlib.util.spec_from_file_location(f"shim_{path.stem}", path)
    shim = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shim)
    assert shim.main is importlib.import_module(module).main
    assert shim.__all__ == ["main"]


def test_an_installed_console_script_runs_with_exit_status_0(tmp_path):
    """Through the wrapper pip wrote (``sys.exit(main())``): ``--help``, and a real run whose status is 0 (not the
    report's object)."""
    exe = shutil.which("sph4-evaluate", path=sysconfig.get_path("scripts")) or shutil.which("sph4-evaluate")
    assert exe is not None, "sph4-evaluate is not installed: pip install -e . again"
    done = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: sph4-evaluate ")
    from agents.commands import evaluate

    assert evaluate.main(["--agents", "geometric", "--n-tasks", "0", "--no-plots", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "eval.md").is_file()


def test_python_dash_m_runs_a_command():
    done = subprocess.run([sys.executable, "-m", "agents.commands.plot_workspace", "--help"], capture_output=True,
                          text=True, timeout=60, check=False, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: sph4-plot-workspace ")
