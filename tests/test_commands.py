"""The console scripts (pyproject's ``[project.scripts]``): each resolves to ``agents.commands.<module>:main``, its
checkout form ``scripts/<module>.py`` runs that same ``main``, its ``--help`` names the console script, and an
installed one runs with exit status 0.

On a core install (none of the extras' packages): every command's ``--help`` works, and a real run that needs an
extra is one line naming it, exit status 2. Checked in subprocesses where the optional packages are blocked
(``sys.modules[name] = None`` before anything imports them: ``import name`` then raises ``ModuleNotFoundError``
with ``.name == name``, as on an install without them); ``tests/wheel_check.sh`` runs ``--help`` on a real one."""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import pkgutil
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

import agents.commands
from agents.support.cli import EXTRA_OF, missing_extra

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


# ------------------------------------------------------------------------------------- without the extras' packages
#: Every module of agents.commands (a new command is covered without being listed here).
COMMANDS = sorted(m.name for m in pkgutil.iter_modules(agents.commands.__path__))
#: The packages a core install lacks, by top-level module: the extras' (agents.support.cli.EXTRA_OF) and these, named
#: whether or not the table has them.
BLOCKED = sorted({*EXTRA_OF, "torch", "stable_baselines3", "yaml", "matplotlib", "scipy", "ray", "optuna", "sympy",
                  "mpmath", "minari", "sb3_contrib", "imageio", "tensorboard", "tqdm", "rich"})
#: Run first in the subprocess: each blocked module is None in sys.modules, so importing it raises
#: ModuleNotFoundError (with .name) as on an install without it.
PRELUDE = f"import sys\nfor name in {BLOCKED!r}:\n    sys.modules[name] = None\n"


def _without_extras(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``agents.commands.<module>.main(argv)`` in a subprocess whose optional packages are blocked (its exit status is
    ``main``'s SystemExit or return value)."""
    code = PRELUDE + f"from agents.commands.{module} import main\nsys.exit(main({argv!r}))\n"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                          cwd=cwd)


def test_every_command_is_checked_without_the_extras():
    assert COMMANDS == sorted(_module(t).removeprefix("agents.commands.") for t in SCRIPTS.values())
    assert set(BLOCKED) >= set(EXTRA_OF)


@pytest.mark.parametrize("module", COMMANDS)
def test_help_works_without_any_extra(module, tmp_path):
    """Each command imports at its top only what a core install has; the rest inside ``run()``, under its guard."""
    done = _without_extras(module, ["--help"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: sph4-{module.replace('_', '-')} "), done.stdout
    assert "Traceback" not in done.stderr, done.stderr


#: Real runs on a core install: (command module, its arguments with {tmp} for the test's folder, the extras the one
#: line may name: the first missing package decides which). Not sph4-generate-catalogue: it writes into the package.
REAL_RUNS = [
    ("evaluate", ["--agents", "paper_ik", "--n-tasks", "0", "--out", "{tmp}/eval"], {"train", "plot"}),
    ("evaluate", ["--agents", "paper_ik", "--mujoco-options", "{servo_lag: 0.05}"], {"train"}),  # yaml, parsing
    ("train", ["--out", "{tmp}/run"], {"train"}),
    ("dataset", ["sph4/x-v0", "--data-path", "{tmp}/datasets"], {"minari"}),
    ("dataset", ["sph4/x-v0", "--env", "backend=mujoco"], {"train"}),  # yaml, while parsing
    ("plot_workspace", ["--out", "{tmp}/w.png"], {"plot"}),
    ("plot_envelope", ["--out", "{tmp}/envelope"], {"plot"}),
    ("singular_report", [], {"analysis"}),
    ("sweep", ["sweeps/singular_weight", "--out", "{tmp}/sweep"], {"train", "sweep"}),
    ("compare_algorithms", ["{tmp}", "--out", "{tmp}/comparison"], {"train", "sweep"}),
    ("train_adaptation", ["--out", "{tmp}/adaptation"], {"train"}),
    ("render_episode", ["--out", "{tmp}/frames"], {"train", "plot"}),
]


@pytest.mark.parametrize(("module", "args", "extras"), REAL_RUNS, ids=[f"{m} {' '.join(a)}" for m, a, _ in REAL_RUNS])
def test_a_run_without_its_extra_is_one_line_naming_it(module, args, extras, tmp_path):
    done = _without_extras(module, [a.replace("{tmp}", str(tmp_path)) for a in args], tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    prog = f"sph4-{module.replace('_', '-')}"
    said = re.fullmatch(rf"{prog}: error: this needs the package '(\w+)', which is not installed: "
                        r"pip install 'sph4-env\[(\w+)\]' .*", lines[0])
    assert said, lines[0]
    package, extra = said.groups()
    assert package in BLOCKED and EXTRA_OF[package] == extra and extra in extras, lines[0]
    assert list(tmp_path.iterdir()) == []  # refused before anything is written


def test_missing_extra_names_the_extra_of_a_known_package_and_nothing_else():
    for name, extra in (("yaml", "train"), ("matplotlib.pyplot", "plot"), ("sympy", "analysis"), ("minari", "minari")):
        line = missing_extra(ModuleNotFoundError(f"No module named {name!r}", name=name))
        assert line is not None and f"'{name.split('.')[0]}'" in line and f"pip install 'sph4-env[{extra}]'" in line
    assert missing_extra(ModuleNotFoundError("No module named 'no_such_package'", name="no_such_package")) is None
    assert missing_extra(ImportError("cannot import name 'x' from 'agents'")) is None  # a bug: no name, a traceback


@pytest.mark.parametrize(("module", "argv", "message"), [
    ("evaluate", ["--no-such-flag"], "sph4-evaluate: error: unrecognized arguments: --no-such-flag"),
    ("evaluate", ["--n-tasks", "-1"], "sph4-evaluate: error: --n-tasks -1 must be >= 0"),
    ("evaluate", ["--mujoco-options", "[1, 2"], "sph4-evaluate: error: argument --mujoco-options: '[1, 2' is not YAML"),
    ("dataset", ["x-v0", "--episodes", "0"], "sph4-dataset: error: --episodes 0 must be >= 1"),
    ("dataset", ["x-v0", "--env", "backend"], "sph4-dataset: error: argument --env: --env 'backend' must look like"),
])
def test_parsing_under_the_guard_still_exits_2_with_one_line(module, argv, message, capsys):
    """evaluate and dataset parse under main_guard (their type functions import yaml): argparse's exits pass
    through it unchanged, and ``--help`` still exits with 0."""
    main = importlib.import_module(f"agents.commands.{module}").main
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith(message) and "Traceback" not in err, err
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0


@pytest.mark.parametrize(("text", "message"), [("env: [unclosed\n", "is not YAML (while parsing a flow sequence)"),
                                               ("- a\n- b\n", "is not a YAML mapping of a run's settings")])
def test_a_models_config_that_is_not_a_yaml_mapping_is_one_line(tmp_path, capsys, text, message):
    """The config.yaml beside a model (agents.evaluation.agents.read_run_config): a RunFolderError naming it."""
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.zip").write_bytes(b"not read: the config is read first")
    (tmp_path / "m" / "config.yaml").write_text(text)
    from agents.commands import evaluate

    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["--model", str(tmp_path / "m" / "model.zip"), "--agents", "--n-tasks", "0", "--no-plots",
                       "--out", str(tmp_path / "eval")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().startswith(f"sph4-evaluate: error: {tmp_path / 'm' / 'config.yaml'} {message}"), err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "eval").exists()
