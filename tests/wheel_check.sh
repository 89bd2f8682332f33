#!/usr/bin/env bash
# The package as a user gets it: build the wheel and the sdist, install the wheel (not editable) into fresh virtual
# environments and use it from a folder outside the repository. Run by .ci/run after the test suite; by hand:
#
#   bash tests/wheel_check.sh [WORK_DIR]      # default: a new temporary folder (removed at the end)
#
# 1. python -m build: the wheel holds the code, the recipes (agents/configs) and the shipped models (agents/models);
#    the sdist holds what building needs, and no tests (they need the checkout: docs/, scripts/).
# 2. The core install (no extras): the env on both backends, one episode each, the shipped data, no sympy (the
#    analysis extra's), and every console script's --help; then the declared MuJoCo floor, in a venv of its own.
# 3. The train extra: load_config() and a recipe by name, a 2,048-step PPO run and its evaluation with the console
#    scripts, and a shipped model evaluated by name.
#    The documentation built against the installed wheel (the docs extra), warnings as errors.
# 4. A wheel built from the sdist has the same files as the wheel.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
python="${PYTHON:-python3}"
if [[ $# -ge 1 ]]; then work="$1"; mkdir -p "$work"; else work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT; fi
work="$(cd "$work" && pwd)"
echo "== wheel check in $work"
logged() {  # logged NAME CMD...: run CMD with its output in $work/NAME.log, shown (its end) only if it fails
    local log="$work/$1.log"; shift
    "$@" >"$log" 2>&1 || { tail -30 "$log"; exit 1; }
}
need_file() {  # need_file PATH MESSAGE: fail unless PATH is a file (a bare `test -f X && echo` cannot fail under -e)
    [[ -f "$1" ]] || { echo "missing: $1" >&2; exit 1; }
    echo "   $2"
}

logged build "$python" -m build --outdir "$work/dist" "$repo"
wheel="$(ls "$work"/dist/*.whl)"
sdist="$(ls "$work"/dist/*.tar.gz)"
echo "== built $(basename "$wheel") ($(du -k "$wheel" | cut -f1) KiB), $(basename "$sdist")"

"$python" - "$wheel" "$sdist" <<'EOF'
import sys, tarfile, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
need = ["agents/configs/ppo.yaml", "agents/configs/ppo_mujoco.yaml", "agents/configs/sweeps/singular_weight.yaml",
        "agents/configs/adaptation/mujoco.yaml", "agents/configs/plants/evaluation.yaml",
        "agents/configs/plants/designs.yaml", "agents/configs/adaptation/mujoco_designs.yaml",
        "agents/models/adaptation_mujoco_designs/estimator.npz",
        "agents/models/ppo_analytic/ppo_analytic.zip", "agents/models/ppo_analytic/vecnormalize.pkl",
        "agents/models/ppo_mujoco/ppo_mujoco.zip", "agents/models/adaptation_mujoco/estimator.npz",
        "agents/commands/train.py", "sph4_env/data/singular_catalogue.json", "sph4_env/data/envelope_7dof.json"]
missing = [n for n in need if n not in names]
assert not missing, f"the wheel lacks {missing}"
assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names), names
assert not any(n.startswith(("tests/", "scripts/", "docs/")) for n in names), "the wheel holds checkout folders"
sdist = tarfile.open(sys.argv[2]).getnames()
assert not any("/tests/" in n for n in sdist), "the sdist holds tests/ without what they need"
print(f"== wheel: {len(names)} files, the recipes and models among them; sdist: {len(sdist)} entries, no tests/")
EOF

outside="$work/outside"   # not the repository: nothing there to import by accident
pip_install() {  # pip install, without this machine's index-location warnings (pip's status is kept)
    local venv="$1"; shift
    "$venv/bin/pip" install -q "$@" 2>&1 | { grep -v "^WARNING: Location" || true; }
    return "${PIPESTATUS[0]}"
}
mkdir -p "$outside"

echo "== core install (no extras)"
"$python" -m venv "$work/core"
pip_install "$work/core" "$wheel"
(cd "$outside" && MUJOCO_GL=egl "$work/core/bin/python" - <<'EOF'
import importlib.util
import gymnasium as gym
import numpy as np
import sph4_env
assert importlib.util.find_spec("sympy") is None, "sympy came with the core install"
assert "site-packages" in sph4_env.__file__, sph4_env.__file__
for backend in ("analytic", "mujoco"):
    env = gym.make("Sph4StraightPath-v0", backend=backend)
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)  # random actions, the same each run
    steps, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps, done = steps + 1, terminated or truncated
    assert np.isfinite(obs).all() and steps > 0
    print(f"   {backend}: one episode, {steps} steps, final deviation {info['deviation_mm']:.2f} mm")
    env.close()
print("   catalogue sets:", len(sph4_env.singular.catalogue().sets))
EOF
)
(cd "$outside" && "$work/core/bin/python" -m sph4_env.singular >/dev/null && echo "   python -m sph4_env.singular: ok")
# Every console script of pyproject.toml's [project.scripts], --help on the core install: a command imports its
# extras' packages only when it runs (tests/test_commands.py checks the same with the packages blocked).
mapfile -t console_scripts < <("$python" - "$repo/pyproject.toml" <<'EOF'
import sys, tomllib
with open(sys.argv[1], "rb") as f:
    print("\n".join(sorted(tomllib.load(f)["project"]["scripts"])))
EOF
)
[[ ${#console_scripts[@]} -gt 0 ]] || { echo "no [project.scripts] in pyproject.toml" >&2; exit 1; }
for script in "${console_scripts[@]}"; do
    log="$work/help-$script.log"
    (cd "$outside" && "$work/core/bin/$script" --help) >"$log" 2>&1 \
        || { echo "$script --help fails on the core install (no extras):" >&2; tail -30 "$log" >&2; exit 1; }
done
echo "   --help of the ${#console_scripts[@]} console scripts: ok"

# The declared MuJoCo floor (pyproject's "mujoco>=X") in a venv of its own (installed over MuJoCo 4 it would keep 4's
# mujoco-core files): the single env and SyncVectorEnv work on it, and the native vector env's MuJoCo batch
# (MuJoCo >= 4) is refused in one line naming it.
floor="$("$python" - "$repo/pyproject.toml" <<'EOF'
import re, sys, tomllib
with open(sys.argv[1], "rb") as f:
    deps = tomllib.load(f)["project"]["dependencies"]
(spec,) = [d for d in deps if re.match(r"mujoco\b", d)]
print(re.fullmatch(r"mujoco>=([0-9.]+)", spec.split(";")[0].strip()).group(1))
EOF
)"
echo "== the MuJoCo floor: mujoco==$floor"
"$python" -m venv "$work/floor"
pip_install "$work/floor" "$wheel" "mujoco==$floor"
(cd "$outside" && MUJOCO_GL=egl "$work/floor/bin/python" - "$floor" <<'EOF'
import sys
import gymnasium as gym
import mujoco
import numpy as np
import sph4_env  # noqa: F401
from gymnasium.utils.env_checker import check_env
assert mujoco.__version__.startswith(sys.argv[1]), mujoco.__version__
env = gym.make("Sph4StraightPath-v0", backend="mujoco")
check_env(env.unwrapped, skip_render_check=True)
obs, _ = env.reset(seed=0)
for _ in range(100):
    obs, *_ = env.step(env.action_space.sample())
assert np.isfinite(obs).all()
sync = gym.make_vec("Sph4StraightPath-v0", num_envs=2, vectorization_mode="sync", backend="mujoco")
sync.reset(seed=0)
sync.step(sync.action_space.sample())
try:
    gym.make_vec("Sph4StraightPath-v0", num_envs=2, backend="mujoco")
except ImportError as err:
    assert "needs MuJoCo >= 4.0" in str(err) and "vectorization_mode='sync'" in str(err), err
else:
    raise AssertionError("the native MuJoCo vector env ran without mujoco.batch")
print(f"   MuJoCo {mujoco.__version__}: the single env (check_env, 100 steps) and SyncVectorEnv work; the native "
      "vector env's batch is refused in one line")
EOF
)

echo "== train extra"
"$python" -m venv "$work/train"
pip_install "$work/train" "$wheel[train]"
export MUJOCO_GL=egl
(cd "$outside" && "$work/train/bin/python" - <<'EOF'
from agents.support.shipped import recipes, shipped_models
from agents.training import config_from_dict, load_config
assert load_config() == config_from_dict({}), "the default recipe is not the defaults"
assert load_config("ppo_mujoco").env.backend == "mujoco"
print(f"   load_config(): ok; {len(recipes())} recipes, models {shipped_models()}")
EOF
)
tiny=(--no-imitation --total-timesteps 2048 --n-envs 4 --set ppo.n_steps=128 --set ppo.batch_size=128
      --set train.checkpoint_freq=1024 --set eval.freq=0 --set eval.final_n_tasks=2 --set eval.final_plots=false
      --set eval.final_baselines=[] --set train.progress_bar=false)
cd "$outside"
logged train "$work/train/bin/sph4-train" "${tiny[@]}" --out run
need_file run/model.zip "sph4-train: 2,048 steps, run/model.zip"
logged eval "$work/train/bin/sph4-evaluate" --model run/model.zip --n-tasks 2 --agents paper_ik --no-plots --out ev
need_file ev/eval.md "sph4-evaluate --model run/model.zip: ev/eval.md"
logged eval2 "$work/train/bin/sph4-evaluate" --model ppo_analytic --n-tasks 2 --agents --no-plots
need_file eval/ppo_analytic/eval.md "sph4-evaluate --model ppo_analytic: eval/ppo_analytic/eval.md"
# The documentation built against the installed wheel (not the checkout's code): the docs extra over the train venv.
pip_install "$work/train" "$wheel[docs]"
logged docs "$work/train/bin/python" -m sphinx -W --keep-going -q -b html "$repo/docs" "$work/docs-html"
need_file "$work/docs-html/api.html" "the documentation builds against the installed wheel, warnings as errors"
cd "$work"

echo "== a wheel from the sdist"
mkdir -p "$work/from_sdist" && tar -xzf "$sdist" -C "$work/from_sdist"
logged build2 "$python" -m build --wheel --outdir "$work/dist2" "$(ls -d "$work"/from_sdist/*/)"
"$python" - "$wheel" "$(ls "$work"/dist2/*.whl)" <<'EOF'
import sys, zipfile
a, b = (sorted(n for n in zipfile.ZipFile(p).namelist() if ".dist-info/" not in n) for p in sys.argv[1:])
assert a == b, f"the sdist's wheel differs: {sorted(set(a) ^ set(b))[:10]}"
print(f"   the same {len(a)} files")
EOF
echo "== wheel check passed"
