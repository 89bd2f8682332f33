"""The package as it is distributed: its package list covers the tree, the recipes and models are found by name,
the README works off the repository, the licence and metadata are there, and the env needs no sympy.

The wheel itself (built, installed into fresh virtual environments, used from outside the checkout) is
``tests/wheel_check.sh``, which ``.ci/run`` runs after this suite."""

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from agents.support.errors import ConfigError, RunFolderError
from agents.support.shipped import (
    models_dir,
    recipe_path,
    recipes,
    recipes_dir,
    resolve_model,
    resolve_recipe,
    shipped_model,
    shipped_models,
)
from agents.training import config_from_dict, load_config

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_package_list_is_every_package_of_the_tree_and_the_two_data_packages():
    tree = {p.parent.relative_to(ROOT).as_posix().replace("/", ".")
            for top in ("sph4_env", "agents") for p in (ROOT / top).rglob("__init__.py")}
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    assert listed == tree | {"agents.configs", "agents.models"}
    assert PYPROJECT["tool"]["setuptools"]["package-dir"] == {"agents.configs": "configs", "agents.models": "models"}


def test_recipes_and_models_are_the_checkouts_folders_by_name():
    assert recipes_dir().resolve() == (ROOT / "configs").resolve()
    assert models_dir().resolve() == (ROOT / "models").resolve()
    on_disk = sorted(p.relative_to(ROOT / "configs").with_suffix("").as_posix() for p in (ROOT / "configs").rglob("*.yaml"))
    assert recipes() == on_disk and "ppo" in on_disk and "sweeps/singular_weight" in on_disk
    assert recipe_path("ppo_mujoco") == recipe_path("ppo_mujoco.yaml") == recipes_dir() / "ppo_mujoco.yaml"
    assert shipped_models() == ["ppo_analytic", "ppo_mujoco", "ppo_task"]
    assert shipped_model("ppo_analytic") == models_dir() / "ppo_analytic" / "ppo_analytic.zip"
    # what a user types: a file wins, else a name; neither is an error that lists the names
    assert resolve_recipe(ROOT / "configs" / "sac.yaml") == ROOT / "configs" / "sac.yaml"
    assert resolve_recipe("sac") == recipes_dir() / "sac.yaml"
    with pytest.raises(FileNotFoundError, match=r"configs/nope.yaml does not exist and is not a recipe's name; the "
                                                r"recipes are: adaptation/mujoco, .*ppo_mujoco"):
        resolve_recipe("configs/nope.yaml")
    with pytest.raises(FileNotFoundError, match=r"\(the recipe 'ppo'\?\)"):
        resolve_recipe("elsewhere/ppo.yaml")
    with pytest.raises(FileNotFoundError, match="is not a shipped model's name; the shipped models are: ppo_analytic, "
                                                "ppo_mujoco"):
        resolve_model("ppo_nope")


def test_load_config_takes_a_recipe_by_name_and_the_default_is_the_defaults():
    assert load_config() == config_from_dict({})
    assert load_config("ppo_mujoco") == load_config(ROOT / "configs" / "ppo_mujoco.yaml")
    assert load_config("ppo_mujoco").env.backend == "mujoco"
    with pytest.raises(ConfigError, match="config file nope does not exist and is not a recipe's name"):
        load_config("nope")


def test_a_shipped_model_is_evaluated_by_name_into_a_folder_of_the_working_directory(tmp_path, monkeypatch):
    from agents.evaluation import evaluate

    monkeypatch.chdir(tmp_path)
    result = evaluate(["ppo_analytic"], [], n_tasks=1, plots=False, progress=False)
    assert "ppo_analytic" in (tmp_path / "eval" / "ppo_analytic" / "eval.md").read_text() and result
    assert (tmp_path / "eval" / "ppo_analytic" / "eval.md").is_file()
    assert not (models_dir() / "ppo_analytic" / "eval-2").exists()  # nothing written beside the shipped model
    with pytest.raises(RunFolderError, match="model ppo_nope does not exist and is not a shipped model's name"):
        evaluate(["ppo_nope"], [], n_tasks=1, plots=False, progress=False)


def test_licence_and_metadata():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert project["authors"] and project["keywords"] and project["urls"]["Documentation"]
    assert any(c.startswith("Topic :: Scientific/Engineering") for c in project["classifiers"])
    assert "sympy" not in " ".join(project["dependencies"])
    assert any(d.startswith("sympy") for d in project["optional-dependencies"]["analysis"])


def test_the_readme_links_and_images_work_off_the_repository():
    """The README is the package index's long description, where a relative link goes nowhere."""
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)\s]+)\)", text) + re.findall(r'src="([^"]+)"', text)
    assert targets, "no links found: the pattern is wrong"
    relative = [t for t in targets if not re.match(r"https?://|#|mailto:", t)]
    assert not relative, relative
    home = PYPROJECT["project"]["urls"]["Source"]
    assert all(t.startswith((home, "https://")) for t in targets)
    # the report's pointer to the definitions goes to the same home
    from agents.evaluation.report import DOCS_URL, UNITS

    assert DOCS_URL.startswith(home) and DOCS_URL in UNITS


def test_the_env_runs_without_sympy_and_the_analysis_says_which_extra_it_needs():
    code = ("import sys; sys.modules['sympy'] = None; sys.modules['mpmath'] = None\n"  # as if not installed
            "import gymnasium as gym, sph4_env\n"
            "for backend in ('analytic', 'mujoco'):\n"
            "    env = gym.make('Sph4StraightPath-v0', backend=backend); env.reset(seed=0)\n"
            "    env.step(env.action_space.sample())\n"
            "gym.make_vec('Sph4StraightPath-v0', num_envs=2).reset(seed=0)\n"
            "from sph4_env.singular import catalogue; catalogue()\n"
            "try:\n"
            "    import sph4_env.analysis.catalogue\n"
            "except ImportError as err:\n"
            "    print(err)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                          env={"MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ("sph4_env.analysis needs sympy, which the package's analysis extra installs: "
                                   "pip install 'sph4-env[analysis]'")


def _site_with_a_second_agents(tmp_path: Path, init: str | None, extra_file: str | None) -> Path:
    """A folder to put first on the path, holding a copy of this ``agents`` package as two distributions that
    both install ``agents/`` would leave it (``init``: the other's ``__init__.py`` over this one's; ``extra_file``: one
    of its modules beside this package's), and the other distribution's metadata (``openai-agents``, top level
    ``agents``)."""
    import shutil

    site = tmp_path / "site"
    shutil.copytree(ROOT / "agents", site / "agents", ignore=shutil.ignore_patterns("__pycache__"))
    if init is not None:
        (site / "agents" / "__init__.py").write_text(init)
    if extra_file is not None:
        (site / "agents" / extra_file).write_text("class Agent:\n    pass\n")
    info = site / "openai_agents-1.0.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: openai-agents\nVersion: 1.0.0\n")
    (info / "top_level.txt").write_text("agents\n")
    return site


def _python(site: Path, code: str) -> subprocess.CompletedProcess:
    import os

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=site.parent,
                          timeout=120, check=False)


def test_a_wing_refuses_to_load_under_another_distributions_agents_and_names_it(tmp_path):
    site = _site_with_a_second_agents(tmp_path, init="from .agent import Agent\n", extra_file="agent.py")
    proc = _python(site, "import agents\nassert agents.Agent\nimport agents.trackers")
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: the import package 'agents' here (") and str(site / "agents") in last, last
    assert "comes from the distribution(s) openai-agents" in last and "virtual environment of its own" in last, last


def test_this_agents_warns_at_import_when_it_replaced_another_distributions(tmp_path):
    site = _site_with_a_second_agents(tmp_path, init=None, extra_file="agent.py")
    proc = _python(site, "import warnings\nwarnings.simplefilter('error')\nimport agents")
    assert proc.returncode == 1
    assert "UserWarning: the folder of the import package 'agents'" in proc.stderr, proc.stderr[-800:]
    assert "1 entries that are not sph4-env's (agent.py), of openai-agents" in proc.stderr, proc.stderr[-800:]
    # alone in its folder: silent, and the wings load
    alone = _site_with_a_second_agents(tmp_path / "alone", init=None, extra_file=None)
    proc = _python(alone, "import warnings\nwarnings.simplefilter('error')\nimport agents.trackers, agents.support")
    assert proc.returncode == 0, proc.stderr[-800:]
