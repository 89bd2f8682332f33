"""The scripts' answer to a user's mistake: one line on stderr naming the value and what is allowed, exit status
2, no traceback, nothing written (scripts/train.py, scripts/evaluate.py, scripts/plot_learning_curves.py: the
checkout forms of sph4-train, sph4-evaluate and sph4-plot-learning-curves, whose names the messages carry)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
PAPER_CASE = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}


def run(script: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPTS / script), *args], capture_output=True, text=True, timeout=300, check=False,
                          cwd=cwd)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("cli")
    (root / "not_json.json").write_text("[{'q_initial': [1, 2")
    (root / "wrong_shape.json").write_text(json.dumps([{"q_initial": [1, 2, 3], "q_goal": [1, 2, 3, 4]}]))
    (root / "tasks.json").write_text(json.dumps([PAPER_CASE]))
    (root / "report").mkdir()
    (root / "report" / "eval.md").write_text("# a report someone made\n")
    (root / "empty_run").mkdir()
    return root


CASES = [
    ("train.py", ["--set", "ppo.gamma=1.5"], ("sph4-train: error: config key ppo.gamma = 1.5 is outside the allowed "
                                             "range [0, 1]")),
    ("train.py", ["--set", "ppo.n_steps=-5"], ("sph4-train: error: config key ppo.n_steps = -5 is outside the allowed "
                                              "range [1, inf)")),
    ("train.py", ["--set", "ppo.lerning_rate=1e-3"], "sph4-train: error: "),
    ("train.py", ["--set", "gamma"], "sph4-train: error: --set 'gamma' must look like SECTION.KEY=VALUE"),
    ("train.py", ["--resume", "no_such_run"], "sph4-train: error: --resume no_such_run: no such run folder"),
    ("train.py", ["--resume", "empty_run"], ("sph4-train: error: --resume empty_run: not a run folder (it has no "
                                            "config.yaml)")),
    ("train.py", ["--config", "missing.yaml"], "sph4-train: error: config file missing.yaml does not exist"),
    ("train.py", ["--backend", "bullet"], "sph4-train: error: argument --backend: invalid choice: 'bullet'"),
    ("evaluate.py", ["--model", "missing.zip"], "sph4-evaluate: error: model missing.zip does not exist"),
    ("evaluate.py", ["--tasks", "not_json.json"], "sph4-evaluate: error: task file not_json.json is not JSON"),
    ("evaluate.py", ["--tasks", "wrong_shape.json"], ("sph4-evaluate: error: wrong_shape.json: task 0 q_initial must "
                                                     "be 4 numbers [q1 deg, q2 mm, q3 deg, q4 mm], got [1, 2, 3]")),
    ("evaluate.py", ["--agents", "clik", "--tasks", "tasks.json", "--out", "report"],
     "sph4-evaluate: error: report already holds a report (eval.md, eval.csv, episodes.csv); pass --force"),
    ("evaluate.py", ["--agents"], "sph4-evaluate: error: nothing to evaluate: give --model and/or --agents"),
    ("plot_learning_curves.py", ["empty_run"], ("sph4-plot-learning-curves: error: empty_run/progress.csv does not "
                                               "exist")),
]


#: The command each checkout script is a shim of (scripts/<name>.py runs agents.commands.<name>.main).
COMMANDS = {"train.py": "train", "evaluate.py": "evaluate", "plot_learning_curves.py": "plot_learning_curves"}


def nothing_written(files: Path, before: list) -> None:
    assert sorted(p.relative_to(files) for p in files.rglob("*")) == before
    assert (files / "report" / "eval.md").read_text() == "# a report someone made\n"


@pytest.mark.parametrize(("script", "args", "message"), CASES, ids=[" ".join(c[1]) for c in CASES])
def test_a_mistake_is_one_line_and_exit_status_2(files, script, args, message, monkeypatch, capsys):
    """In the test's process (a second each less than a fresh interpreter): the command's main, as the script runs it."""
    before = sorted(p.relative_to(files) for p in files.rglob("*"))
    monkeypatch.chdir(files)
    main = importlib.import_module(f"agents.commands.{COMMANDS[script]}").main
    with pytest.raises(SystemExit) as exit_:
        main(args)
    out, err = capsys.readouterr()
    assert exit_.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), err
    assert "Traceback" not in err and out == ""
    nothing_written(files, before)


@pytest.mark.parametrize("script", sorted(COMMANDS))
def test_each_script_answers_a_mistake_as_its_command_does(files, script):
    """The scripts themselves, in a fresh interpreter: their first case's one line, exit status 2."""
    _, args, message = next(case for case in CASES if case[0] == script)
    before = sorted(p.relative_to(files) for p in files.rglob("*"))
    proc = run(script, *args, cwd=files)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    nothing_written(files, before)
