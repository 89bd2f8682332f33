"""agents.sweeps: the sweep file's checks and expansion, and the seeds' statistics against
hand computations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.sweeps import (
    SweepError,
    configuration_label,
    iqm,
    iqm_ci,
    load_sweep,
    parse_sweep,
    probability_of_improvement,
)

ROOT = Path(__file__).resolve().parents[1]
BASE = str(ROOT / "configs" / "ppo_residual.yaml")


def sweep(tmp_path, **content) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({"base": BASE, **content}, sort_keys=False))
    return path


def test_a_grid_expands_to_its_cartesian_product_and_each_trial_to_its_config(tmp_path):
    spec = load_sweep(sweep(tmp_path, set={"train.total_timesteps": 1000},
                            grid={"policy.residual_scale": [0.1, 0.25], "env.reward_weights.deviation": [1.0, 4.0, 8.0]},
                            seeds=[0, 3]))
    configurations = spec.configurations()
    assert len(configurations) == 6 and configurations[0] == {"policy.residual_scale": 0.1,
                                                              "env.reward_weights.deviation": 1.0}
    cfg = spec.config(configurations[-1], 3)
    assert (cfg.policy.residual_scale, cfg.env.reward_weights["deviation"], cfg.train.seed,
            cfg.train.total_timesteps) == (0.25, 8.0, 3, 1000)
    assert cfg.env.reward_weights["progress"] == 200.0  # a mapping key is merged, not replaced
    assert configuration_label(configurations[0]) == "policy.residual_scale=0.1, env.reward_weights.deviation=1.0"
    assert load_sweep(sweep(tmp_path)).configurations() == [{}]


def test_variants_are_a_grid_axis_of_named_override_sets(tmp_path):
    spec = load_sweep(sweep(tmp_path, set={"train.total_timesteps": 1000}, seeds=[1],
                            variants={"expert": {}, "scratch": {"policy.residual": None, "policy.residual_scale": 0.5}},
                            grid={"ppo.n_epochs": [2, 5]}))
    configurations = spec.configurations()
    assert configurations == [{"variant": v, "ppo.n_epochs": n} for v in ("expert", "scratch") for n in (2, 5)]
    assert spec.flat_overrides(configurations[3], 1) == {"train.total_timesteps": 1000, "policy.residual": None,
                                                         "policy.residual_scale": 0.5, "ppo.n_epochs": 5,
                                                         "train.seed": 1}
    cfg = spec.config(configurations[3], 1)
    assert (cfg.policy.residual, cfg.policy.residual_scale, cfg.ppo.n_epochs) == (None, 0.5, 5)
    assert spec.config(configurations[0], 1).policy.residual == "paper_ik"  # the base's
    assert configuration_label(configurations[1]) == "variant='expert', ppo.n_epochs=5"


@pytest.mark.parametrize(("content", "message"), [
    ({"grdi": {}}, r"unknown key 'grdi' \(valid: \['base', 'set', 'variants', 'grid'"),
    ({"variants": {"a": {"ppo.n_epochs": 3}}, "grid": {"ppo.n_epochs": [3, 4]}}, "config key ppo.n_epochs is given twice"),
    ({"variants": {"a": [1]}}, "variants must map a name to a mapping of config keys"),
    ({"variants": {"a": {}}, "search": {"ppo.learning_rate": {"uniform": [1e-5, 1e-3]}}, "num_samples": 2,
      "metric": "success_rate", "mode": "max"}, "search samples its own configurations: drop grid and variants"),
    ({"variants": {"quiet": {"eval.final": False}}}, r"configuration variant='quiet'\): eval.final is off"),
    ({"grid": {"ppo.learnin_rate": [1e-4]}}, r"configuration ppo.learnin_rate=0.0001\): .*unknown config key ppo.learnin_rate"),
    ({"grid": {"ppo.learning_rate": [1e-4, -1.0]}}, r"configuration ppo.learning_rate=-1.0\): .*outside the allowed range"),
    ({"grid": {"ppo.learning_rate": []}}, "grid.ppo.learning_rate must be a non-empty list"),
    ({"set": {"learning_rate": 1e-4}}, "config key 'learning_rate' must look like SECTION.KEY"),
    ({"seeds": [0, 0]}, r"seeds \[0, 0\] repeat a seed"),
    ({"seeds": [-1]}, "seeds must be a non-empty list of integers >= 0"),
    ({"set": {"train.seed": 3}}, "train.seed is the sweep's own"),
    ({"search": {"ppo.learning_rate": {"loguniform": [0.0, 1e-3]}}, "num_samples": 2, "metric": "success_rate",
      "mode": "max"}, "loguniform needs low > 0"),
    ({"search": {"ppo.learning_rate": {"gauss": [0.0, 1.0]}}}, r"must be one of \{uniform, loguniform, randint, choice"),
    ({"search": {"ppo.learning_rate": {"uniform": [1e-5, 1e-3]}}, "num_samples": 2, "metric": "reward",
      "mode": "max"}, "search needs metric, one of"),
    ({"search": {"ppo.n_epochs": {"choice": [3, 0]}}, "num_samples": 2, "metric": "success_rate", "mode": "max"},
     r"configuration ppo.n_epochs=0\): .*outside the allowed range"),
    ({"metric": "success_rate"}, "num_samples, metric and mode belong to a search"),
    ({"set": {"ppo.n_epochs": 3}, "grid": {"ppo.n_epochs": [3, 4]}}, "config key ppo.n_epochs is given twice"),
])
def test_bad_sweep_files_are_one_line_errors_before_any_trial(tmp_path, content, message):
    with pytest.raises(SweepError, match=message) as err:
        load_sweep(sweep(tmp_path, **content))
    assert "\n" not in str(err.value)


def test_the_file_itself_must_be_a_readable_mapping_with_a_base(tmp_path):
    with pytest.raises(SweepError, match="does not exist"):
        load_sweep(tmp_path / "none.yaml")
    with pytest.raises(SweepError, match="expected a mapping"):
        parse_sweep([1, 2], tmp_path / "x.yaml")
    with pytest.raises(SweepError, match="'base' must name a training config"):
        parse_sweep({"seeds": [0]}, tmp_path / "x.yaml")
    with pytest.raises(SweepError, match="config file .* does not exist"):
        parse_sweep({"base": "configs/nothing.yaml"}, tmp_path / "x.yaml")


def test_iqm_and_its_interval_by_hand():
    values = [1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0, 7.0]  # sorted: 1 2 | 3 4 5 6 | 7 100 -> 4.5
    assert iqm(values) == pytest.approx(4.5)
    assert iqm([0.2, 0.4, 0.9, 0.3, 0.5]) == pytest.approx((0.3 + 0.4 + 0.5) / 3)  # 1 cut at each end of 5
    low, high = iqm_ci(values)
    assert low <= iqm(values) <= high and low >= 1.0 and high <= 100.0
    assert iqm_ci([0.7]) == (0.7, 0.7) and iqm_ci([0.5, 0.5, 0.5]) == (0.5, 0.5)
    assert iqm_ci(values, seed=1) == iqm_ci(values, seed=1)  # seeded: a report is reproducible
    with pytest.raises(ValueError, match="finite"):
        iqm([1.0, float("nan")])


def test_the_probability_of_improvement_by_hand():
    x, y = [0.9, 0.95, 0.97], [0.9, 0.8]  # pairs: (0.9,0.9) tie, the other five x wins -> (5 + 0.5) / 6
    p, low, high = probability_of_improvement(x, y)
    assert p == pytest.approx(5.5 / 6) and low <= p <= high <= 1.0
    assert probability_of_improvement(y, x)[0] == pytest.approx(0.5 / 6)
    assert probability_of_improvement([0.1, 0.2], [0.15, 0.3], higher_is_better=False)[0] == pytest.approx(0.75)
    assert probability_of_improvement([1.0], [0.5, 0.7]) == (1.0, 1.0, 1.0)
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 1.0, 40), rng.normal(0.0, 1.0, 40)
    from scipy.stats import mannwhitneyu

    assert probability_of_improvement(a, b)[0] == pytest.approx(mannwhitneyu(a, b).statistic / 1600)


def test_the_report_has_the_issues_shape_and_the_hand_computed_statistics(tmp_path):
    from agents.sweeps.report import TrialResult, summarize, write_report

    base, variant = {}, {"policy.residual_scale": 0.1}
    success = {0: 0.98, 1: 0.96, 2: 1.0}
    trials = [TrialResult(base, s, {"success_rate": success[s], "mean_deviation_mm": 0.1 * (s + 1),
                                    "wall_seconds": 100.0 + s}) for s in (2, 0, 1)]
    trials += [TrialResult(variant, s, {"success_rate": 0.9, "mean_deviation_mm": 0.5, "wall_seconds": 90.0})
               for s in (0, 1, 2)]
    report = summarize(trials, trials_completed_now=4)
    assert report["trials_completed_now"] == 4 and [c["overrides"] for c in report["configs"]] == [base, variant]
    first = report["configs"][0]
    assert first["seeds"] == [0, 1, 2]  # sorted by seed
    m = first["metrics"]["success_rate"]
    assert m["values"] == [0.98, 0.96, 1.0] and m["iqm"] == pytest.approx(0.98)  # seeds 0, 1, 2; trimmed mean of 3
    assert m["ci_low"] <= m["iqm"] <= m["ci_high"]
    assert set(first["metrics"]) == {"success_rate", "mean_deviation_mm", "wall_seconds"}  # only what trials have
    poi = report["configs"][1]["probability_of_improvement"]
    assert poi["value"] == 0.0 and poi["over"] == "base"  # 0.9 < every base seed
    later = report["configs"][1]["metrics"]
    assert later["mean_deviation_mm"]["improvement_over_first"]["value"] == 0.0  # 0.5 mm > 0.1, 0.2, 0.3: worse
    assert later["wall_seconds"]["improvement_over_first"]["value"] == 1.0  # 90 s < 100, 101, 102 s: lower is better
    assert "improvement_over_first" not in first["metrics"]["success_rate"]
    files = write_report(report, tmp_path / "sweep", title="test sweep")
    assert json.loads(files["json"].read_text()) == json.loads(json.dumps(report))
    text = files["markdown"].read_text()
    assert "## policy.residual_scale=0.1" in text and "Probability of improvement over base" in text
    assert files["plot"].stat().st_size > 1000


def test_every_shipped_sweep_file_resolves_to_valid_training_configs():
    """Each file of configs/sweeps/ loads and every trial of it is a config the trainer accepts (a typo in a
    variant's key or value is caught here, not an hour into a sweep)."""
    from pathlib import Path

    from agents.sweeps.spec import load_sweep

    files = sorted((Path(__file__).resolve().parents[1] / "configs" / "sweeps").glob("*.yaml"))
    assert files
    for path in files:
        spec = load_sweep(path)
        for configuration in spec.configurations():
            cfg = spec.config(configuration, spec.seeds[0])
            assert cfg.train.seed == spec.seeds[0]
    weights = load_sweep(files[[p.name for p in files].index("singular_weight.yaml")])
    assert [weights.config(c, 0).env.reward_weights["singular"] for c in weights.configurations()] == [0.0, 1.0, 4.0, 16.0]
