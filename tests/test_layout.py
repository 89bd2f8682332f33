"""The package's shape: no import circles, the env's layer never imports the analysis, the plots or the agents,
and making and stepping the env loads neither sympy nor matplotlib."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sph4_env", "agents")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, module: str, *, top_level_only: bool) -> set[str]:
    """The package modules ``module`` imports (absolute names; ``from x import y`` counts ``x.y`` if it is a module)."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.If) and top_level_only:  # `if TYPE_CHECKING:` blocks import nothing at run time
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in found if m.split(".")[0] in PACKAGES}


def _graph(top_level_only: bool) -> dict[str, set[str]]:
    files = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    return {m: {i for i in _imports(p, m, top_level_only=top_level_only) if i in files and i != m}
            for m, p in files.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _package_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Cycles between modules, not counting a package's own ``__init__`` re-exporting its submodules (an edge
    from a package to its own submodule is how a package is assembled, not a dependency)."""
    trimmed = {m: {i for i in deps if not i.startswith(m + ".")} for m, deps in graph.items()}
    return _cycles(trimmed)


def test_no_module_imports_itself_back_at_import_time():
    assert _package_cycles(_graph(top_level_only=True)) == []


def test_no_circles_counting_the_imports_inside_functions():
    assert _package_cycles(_graph(top_level_only=False)) == []


def test_the_env_layer_imports_neither_the_analysis_nor_the_plots_nor_the_agents():
    graph = _graph(top_level_only=True)
    env_layer = [m for m in graph if m.startswith("sph4_env") and not m.startswith(("sph4_env.analysis",
                                                                                    "sph4_env.plots"))]
    for m in env_layer:
        bad = {i for i in graph[m] if i.startswith(("sph4_env.analysis", "sph4_env.plots", "agents"))}
        assert not bad, (m, bad)
    # Inside functions: only the catalogue's derivation, for an arm other than the paper's (the README says so).
    deep = _graph(top_level_only=False)
    reaching = {(m, i) for m in env_layer for i in deep.get(m, ())
                if i.startswith(("sph4_env.analysis", "sph4_env.plots", "agents"))}
    assert reaching == {("sph4_env.singular", "sph4_env.analysis.catalogue")}, reaching


def test_making_and_stepping_the_env_loads_neither_sympy_nor_matplotlib():
    code = ("import sys, gymnasium as gym, sph4_env\n"
            "env = gym.make('Sph4StraightPath-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
            "venv = gym.make_vec('Sph4StraightPath-v0', num_envs=4, vectorization_mode='vector_entry_point')\n"
            "venv.reset(seed=0); venv.step(venv.action_space.sample())\n"
            "print(sorted(m for m in ('sympy', 'matplotlib', 'mujoco', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_the_training_config_loads_without_torch_or_stable_baselines3():
    """The config and its checks take the tracker and expert names from ``agents.trackers.factory``, not from the
    modules that need the training stack; only the probe of a named ``train.device`` imports torch."""
    code = ("import sys\nfrom agents.training import config_from_dict, overrides_from_cli\n"
            "sets = ['eval.final_baselines=[paper_ik_servo]', 'train.device=auto', 'bc.expert=plan']\n"
            "config_from_dict(overrides_from_cli(sets))\n"
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
