"""Plants off the design (sph4_env.plants, MujocoParams' plant fields, sph4_env.sensor) and the trackers that
face them: every value validated, a plant drawn per episode (single and vector env, seeded), each sub-env
simulating its plant as a single env of that plant does, the oracle's sag exact on a perturbed plant, the
adaptive tracker's estimate converging, the encoders' noise and delay (the reward reading the truth), the
``--plants`` report, the optimality gap and the policy's history."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from lockstep import assert_same_actions, step_alike
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack
from tiny_config import tiny_config

from agents import training as train
from agents.evaluation import evaluate
from agents.evaluation.plants import Plant, PlantFileError, load_plants
from agents.evaluation.robustness import optimality_gap
from agents.evaluation.tasks import PAPER_CASES, default_tasks
from agents.policy.input import PolicyInput
from agents.trackers.adapter import EnvTracker
from agents.training.sb3 import HistoryVecEnv
from sph4_env.arm import DEFAULT_JOINT_SPEEDS, PAPER_ARM
from sph4_env.backends.mujoco import MujocoBackend, MujocoParams
from sph4_env.kinematics import forward
from sph4_env.plants import PLANT_FIELDS, PlantDistribution
from sph4_env.vector_env import Sph4StraightPathVectorEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RANGES = {"plant_mass_scale": [0.5, 2.0], "payload_mass": [0.0, 0.3], "plant_lag_scale": [1.0, 2.0],
          "plant_damping_scale": [1.0, 3.0], "plant_frictionloss": [0.0, 0.01]}
HEAVY = {"plant_mass_scale": 2.0, "payload_mass": 0.3, "plant_lag_scale": 1.5}


def _case(k: int = 1) -> dict:
    return {"q_initial": PAPER_CASES[k]["q_initial"], "q_goal": PAPER_CASES[k]["q_goal"]}


# ============================================================================= values
@pytest.mark.parametrize(("field", "value", "match"), [
    ("payload_mass", -0.1, r"MujocoParams.payload_mass = -0.1 must be >= 0"),
    ("plant_mass_scale", 0.0, r"MujocoParams.plant_mass_scale = 0.0 must be > 0"),
    ("plant_lag_scale", math.nan, r"MujocoParams.plant_lag_scale = nan must be a finite number"),
    ("plant_frictionloss", 1.0, r"MujocoParams.plant_frictionloss = 1.0 must be < 1"),
    ("encoder_noise_mm", -1.0, r"MujocoParams.encoder_noise_mm = -1.0 must be >= 0"),
    ("observation_delay", 2, r"MujocoParams.observation_delay = 2 must be 0 or 1"),
])
def test_plant_fields_are_checked_naming_the_value_and_the_range(field, value, match):
    with pytest.raises(ValueError, match=match):
        MujocoParams(**{field: value})
    with pytest.raises(ValueError, match=match):  # as an env option too
        gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={field: value})


@pytest.mark.parametrize(("option", "match"), [
    ({"plant_mass_scale": [2.0, 1.0]}, r"plant_mass_scale = \[2.0, 1.0\] must be two finite numbers, low <= high"),
    ({"plant_frictionloss": [0.0, 1.5]}, r"plant_distribution.plant_frictionloss = 1.5 must be < 1"),
    ({"servo_lag": [0.02, 0.05]}, r"'servo_lag' is not a plant field"),
    ({"ranges": RANGES, "pool": 0}, r"plant_distribution pool = 0 must be an integer >= 1"),
    ({"ranges": RANGES, "poool": 3}, r"unknown keys \['poool'\]"),
])
def test_a_bad_plant_distribution_is_refused(option, match):
    with pytest.raises(ValueError, match=match):
        gym.make("Sph4StraightPath-v0", backend="mujoco", plant_distribution=option)


def test_a_servo_faster_than_the_timestep_allows_is_refused_as_servo_lag_is():
    """The plant's servos lag ``servo_lag × plant_lag_scale``: that lag obeys servo_lag's own rule (at least twice the
    timestep), as a field and as a plant distribution's range (at construction, not at a later reset); at the
    bound the joints stand still under zero commands."""
    rule = r"plant_lag_scale = 0.1 makes the servos' lag .* = 0.0025 s, which must be >= 2 x timestep = 0.02 s " \
           r"\(plant_lag_scale >= 0.8 at servo_lag 0.025 s\)"
    with pytest.raises(ValueError, match=rule):
        gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"plant_lag_scale": 0.1})
    with pytest.raises(ValueError, match="plant_lag_scale = 0.5 makes the servos' lag .* >= 2 x timestep = 0.004 s"):
        gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"timestep": 0.002, "servo_lag": 0.005,
                                                                          "plant_lag_scale": 0.5})
    with pytest.raises(ValueError, match=rule):
        gym.make("Sph4StraightPath-v0", backend="mujoco", plant_distribution={"plant_lag_scale": [0.1, 2.0]})
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"plant_lag_scale": 0.8})
    env.reset(seed=0)
    joints = []
    for _ in range(30):
        env.step(np.zeros(4, dtype=np.float32))
        joints.append(env.unwrapped.joints)
    assert np.std(np.array(joints)[10:], axis=0).max() < 1e-6  # at rest (0.1 gave q4 a 10 mm std before the rule)


def test_a_plant_distribution_needs_mujoco_and_its_config_keys_are_checked():
    with pytest.raises(ValueError, match="needs backend='mujoco'"):
        gym.make("Sph4StraightPath-v0", plant_distribution=RANGES)
    with pytest.raises(train.ConfigError, match=r"env.plant_distribution"):
        tiny_config(env={"backend": "mujoco", "plant_distribution": {"payload_mass": [0.5, 0.1]}})
    with pytest.raises(train.ConfigError, match="cannot be combined: the native env runs either a mixture of models or a pool"):
        tiny_config(env={"backend": "mujoco", "plant_distribution": RANGES}, train={"plant_variants": [{}]})
    with pytest.raises(train.ConfigError, match=r"policy.history = 3 needs bc.enabled = false"):
        tiny_config(policy={"history": 3}, bc={"enabled": True})
    with pytest.raises(train.ConfigError, match=r"policy.history"):
        tiny_config(policy={"history": 0})


def test_the_design_is_what_a_controller_knows():
    params = MujocoParams(**HEAVY, encoder_noise_mm=0.1)
    assert params.design() == MujocoParams() and MujocoParams().is_design
    assert not params.is_design and not params.model_is_design
    assert MujocoParams(encoder_noise_mm=0.1).model_is_design  # a sensor changes the reading, not the model
    assert set(PLANT_FIELDS) <= set(MujocoParams.__dataclass_fields__)


# ============================================================================= the oracle's sag
@pytest.mark.parametrize("q_deg", [(17.0, 80.0, 30.0, 60.0), (57.0, 20.0, -50.0, 90.0), (115.0, 120.0, 100.0, 10.0)])
def test_the_oracle_sag_is_the_perturbed_plant_at_rest(q_deg):
    """Held still, a plant 2x heavier with a 0.3 kg payload and 1.5x slower servos comes to rest where
    plant_settled_joints says (its own sag), millimetres from where the design's sag model puts it."""
    plant = MujocoBackend.from_options(PAPER_ARM, 0.05, DEFAULT_JOINT_SPEEDS, HEAVY)
    q = np.array([math.radians(q_deg[0]), q_deg[1], math.radians(q_deg[2]), q_deg[3]])
    plant.reset(q)
    for _ in range(60):  # 3 s: the servos settle in ~0.2 s
        plant.step(np.zeros(4))
    np.testing.assert_allclose(plant.joints(), plant.plant_settled_joints(), atol=1e-8)
    assert np.abs(plant.joints() - plant.settled_joints()).max() > 1.0  # the design's model: off by mm
    design = MujocoBackend()
    np.testing.assert_array_equal(plant.gravity_sag.coef, design.gravity_sag.coef)  # what the controller knows


def test_the_oracle_is_the_servo_tracker_on_the_design_plant():
    env = gym.make("Sph4StraightPath-v0", backend="mujoco")
    assert_same_actions(env, EnvTracker("paper_ik_oracle"), EnvTracker("paper_ik_servo"), _case(), 20)


# ============================================================================= the adaptive tracker
def test_the_adaptive_estimate_converges_to_the_plants_sag():
    """On a plant the design does not know (2x heavier, 0.3 kg payload), the adaptive tracker's settled joints
    start at the design's and, from the servo errors it measures, come to the plant's own (the oracle's)."""
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"plant_mass_scale": 2.0,
                                                                              "payload_mass": 0.3})
    u = env.unwrapped
    tracker = EnvTracker("paper_ik_adaptive")
    obs, _ = env.reset(options=_case())
    tracker.reset(env)

    def errors():
        estimate = tracker.tracker.reference(u.servo_readings[None])[0]
        return np.abs(estimate - u.plant_settled_joints).max(), np.abs(u.settled_joints - u.plant_settled_joints).max()

    first = errors()
    assert first[0] == pytest.approx(first[1]) and first[1] > 2.0  # the prior: the design, 2 mm short
    late = []
    for k in range(200):
        obs, _, terminated, truncated, info = env.step(tracker.act(obs, env))
        if k >= 15:
            late.append(errors())
        if terminated or truncated:
            break
    assert info["is_success"]
    estimate, design = np.mean(late, axis=0)
    assert estimate < 0.25 * design, (estimate, design)


# ============================================================================= plants per episode
def test_the_single_env_draws_a_plant_per_reset_from_its_seed():
    def plants(seed):
        env = gym.make("Sph4StraightPath-v0", backend="mujoco", plant_distribution={"ranges": RANGES})
        out = [env.reset(seed=seed)[1]["plant"]] + [env.reset()[1]["plant"] for _ in range(2)]
        return env, out

    env, drawn = plants(3)
    assert plants(3)[1] == drawn and plants(4)[1] != drawn
    assert drawn[0] != drawn[1] != drawn[2]
    for plant in drawn:
        assert set(plant) == set(RANGES)
        assert all(RANGES[k][0] <= v <= RANGES[k][1] for k, v in plant.items())
    params = env.unwrapped.simulation.params  # the last episode's plant is the one simulated
    assert {k: getattr(params, k) for k in RANGES} == drawn[2]


def test_each_sub_env_simulates_the_plant_it_drew_as_a_single_env_of_it():
    n = 6
    dist = {"ranges": RANGES, "pool": 4, "seed": 1}
    venv = Sph4StraightPathVectorEnv(n, backend="mujoco", plant_distribution=dist, max_episode_steps=5)
    venv.reset(seed=0, options=_case())
    pool = PlantDistribution.from_option(dist).pool_plants()
    plants = venv.plants
    assert all(p in pool for p in plants) and len({str(p) for p in plants}) > 1
    singles = [gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options=p) for p in plants]
    for env in singles:
        env.reset(options=_case())
    step_alike(venv, singles, 4)
    for k, env in enumerate(singles):
        np.testing.assert_allclose(venv.joints[k], env.unwrapped.joints, atol=1e-9)
        np.testing.assert_allclose(venv.plant_settled_joints[k], env.unwrapped.plant_settled_joints, atol=1e-9)
    # every episode draws again: after the 5-step limit the sub-envs restart on other plants of the pool
    for _ in range(3):
        venv.step(np.zeros((n, 4)))
    assert venv.plants != plants and all(p in pool for p in venv.plants)
    again = Sph4StraightPathVectorEnv(n, backend="mujoco", plant_distribution=dist, max_episode_steps=5)
    again.reset(seed=0, options=_case())
    assert again.plants == plants  # seeded


# ============================================================================= encoders
def test_encoder_noise_and_delay_change_the_reading_not_the_reward():
    noisy = gym.make("Sph4StraightPath-v0", backend="mujoco",
                     mujoco_options={"encoder_noise_mm": 0.5, "encoder_noise_deg": 0.2})
    u = noisy.unwrapped
    noisy.reset(seed=0, options=_case())
    error, deviations = [], []
    rng = np.random.default_rng(0)
    for _ in range(150):
        _, _, terminated, truncated, info = noisy.step(rng.uniform(-0.3, 0.3, 4))
        true_q = u.simulation.joints()
        error.append(u.joints - true_q)
        # the reward and metrics read the true tip: its distance to the task's line
        a, b = forward(np.array(u.task.q_initial)), forward(np.array(u.task.q_goal))
        tip = u.simulation.tip()
        t = np.clip(np.dot(tip - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        deviations.append((info["deviation_mm"], np.linalg.norm(tip - (a + t * (b - a)))))
        if terminated or truncated:
            break
    std = np.std(error, axis=0)
    np.testing.assert_allclose(std[[1, 3]], 0.5, rtol=0.2)
    np.testing.assert_allclose(np.degrees(std[[0, 2]]), 0.2, rtol=0.2)
    np.testing.assert_allclose(*np.array(deviations).T, atol=1e-9)

    delayed = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"observation_delay": 1})
    u = delayed.unwrapped
    delayed.reset(seed=0, options=_case())
    previous = u.simulation.joints()
    for _ in range(5):
        delayed.step(np.full(4, 0.5))
        np.testing.assert_array_equal(u.joints, previous)  # the step before's joints
        assert np.abs(u.simulation.joints() - previous).max() > 1e-3
        previous = u.simulation.joints()


# ============================================================================= the --plants report
def test_the_plants_report_runs_every_agent_on_every_plant(tmp_path):
    tasks = [dict(c) for c in PAPER_CASES[:1]] + default_tasks(n_tasks=3)[2:3]
    plants = [Plant("design", {}), Plant("heavy", {"plant_mass_scale": 2.0, "payload_mass": 0.3})]
    agents = ["paper_ik_servo", "paper_ik_oracle"]
    result = evaluate([], agents, tasks=tasks, plants=plants, out=tmp_path / "eval", env_kwargs={"backend": "mujoco"})
    assert set(result["plants"]) == {"design", "heavy"}
    # the same numbers as a plain evaluation on that plant
    alone = evaluate([], agents, tasks=tasks, out=tmp_path / "alone", plots=False,
                     env_kwargs={"backend": "mujoco", "mujoco_options": plants[1].mujoco_options})
    assert result["plants"]["heavy"] == alone["agents"]
    design = result["plants"]["design"]
    assert design["paper_ik_servo"] == design["paper_ik_oracle"]  # the oracle knows nothing more on the design
    heavy = result["plants"]["heavy"]
    assert heavy["paper_ik_oracle"]["mean_deviation_mm"] < 0.5 * heavy["paper_ik_servo"]["mean_deviation_mm"]
    report = (tmp_path / "eval" / "eval.md").read_text()
    assert "| heavy | paper_ik_oracle |" in report and "| design | paper_ik_servo |" in report
    assert (tmp_path / "eval" / "robustness.png").stat().st_size > 10_000
    assert (tmp_path / "eval" / "plants" / "heavy" / "eval.md").is_file()


def test_plant_files_are_checked_and_the_shipped_set_spans_the_ranges(tmp_path):
    bad = {"twice.yaml": "- {name: a, mujoco_options: {}}\n- {name: a, mujoco_options: {}}\n",
           "option.yaml": "- {name: a, mujoco_options: {payload_mass: -1}}\n",
           "unknown.yaml": "- {name: a, mujoco_options: {mass: 2}}\n", "empty.yaml": "[]\n"}
    matches = {"twice.yaml": "given twice", "option.yaml": "payload_mass = -1 must be >= 0",
               "unknown.yaml": r"unknown mujoco_options \['mass'\]", "empty.yaml": "non-empty list"}
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(PlantFileError, match=matches[name]):
            load_plants(tmp_path / name)
    shipped = load_plants(os.path.join(ROOT, "configs", "plants", "evaluation.yaml"))
    values = {f: [p.mujoco_options.get(f, PLANT_FIELDS[f]) for p in shipped] for f in PLANT_FIELDS}
    assert min(values["plant_mass_scale"]) == 0.5 and max(values["plant_mass_scale"]) == 2.0
    assert max(values["payload_mass"]) == 0.3 and max(values["plant_lag_scale"]) == 2.0
    assert max(values["plant_damping_scale"]) == 3.0
    assert any(len(p.mujoco_options) >= 2 for p in shipped)  # combinations


def test_the_design_set_varies_what_a_controller_knows_and_every_entry_builds():
    """configs/plants/designs.yaml: servos re-tuned for 0.6-2x the lag, lighter and heavier parts, each entry off the
    design in a design field (what the adaptation module never trained on: its config leaves them at the design)
    and some with off-design plants on top; every entry's MuJoCo model builds."""
    from agents.evaluation.robustness import check_plant_envs
    from agents.training.adaptation import load_adaptation_config
    from sph4_env.backends.mujoco import DEFAULT_TIMESTEP, MujocoParams

    designs = load_plants(os.path.join(ROOT, "configs", "plants", "designs.yaml"))
    design = MujocoParams()
    design_values = {f: getattr(design, f) for f in set(MujocoParams.__dataclass_fields__) - set(PLANT_FIELDS)}
    design_values["timestep"] = DEFAULT_TIMESTEP
    for plant in designs:
        changed = {k for k, v in plant.mujoco_options.items() if k in design_values and v != design_values[k]}
        assert changed, plant.name  # a design variant, not a plant of the design
    lags = [p.mujoco_options.get("servo_lag", design.servo_lag) / design.servo_lag for p in designs]
    assert min(lags) == pytest.approx(0.6) and max(lags) == pytest.approx(2.0)
    masses = [p.mujoco_options.get("carriage_mass", design.carriage_mass) / design.carriage_mass for p in designs]
    assert min(masses) < 1 < max(masses)
    assert sum(any(k in PLANT_FIELDS for k in p.mujoco_options) for p in designs) >= len(designs) // 2
    trained = load_adaptation_config(os.path.join(ROOT, "configs", "adaptation", "mujoco.yaml"))
    assert not (trained.env.get("mujoco_options") or {})  # trained on the design's fields only
    check_plant_envs(designs, {"backend": "mujoco"})


def test_the_optimality_gap_is_each_models_distance_to_the_reference():
    metrics = {"paper_ik": {"mean_return": 10.0, "mean_deviation_mm": 0.0, "episode_length": 30.0},
               "m": {"mean_return": 7.5, "mean_deviation_mm": 0.25, "episode_length": 33.0}}
    gap = optimality_gap(metrics, ["m"])["m"]
    assert gap == pytest.approx({"return_gap": 2.5, "mean_deviation_gap_mm": 0.25, "steps_ratio": 1.1})


def test_the_analytic_report_gives_a_models_optimality_gap(tmp_path):
    model = os.path.join(ROOT, "models", "ppo_analytic", "ppo_analytic.zip")
    tasks = [dict(c) for c in PAPER_CASES]
    result = evaluate([model], ["paper_ik"], tasks=tasks, out=tmp_path / "eval", plots=False)
    assert result["optimality_gap"] == optimality_gap(result["agents"], ["ppo_analytic"])
    assert result["agents"]["paper_ik"]["mean_deviation_mm"] < 1e-6  # the exact tracker
    assert "## Optimality gap to `paper_ik`" in (tmp_path / "eval" / "eval.md").read_text()


# ============================================================================= memory
def test_the_history_is_vecframestack_and_evaluation_stacks_the_same_way():
    """PolicyInput.history_stack (the evaluation's, one env) gives what HistoryVecEnv (training's) gives, episode
    starts included; HistoryVecEnv's state round-trips."""

    class Counter(gym.Env):
        observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
        action_space = spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            self.t = 0
            return np.full(3, 100.0, np.float32), {}

        def step(self, action):
            self.t += 1
            return np.full(3, self.t, np.float32), 0.0, self.t == 4, False, {}

    train_side = HistoryVecEnv(DummyVecEnv([Counter]), 3)
    assert isinstance(train_side, VecFrameStack)
    stack = PolicyInput(history=3).history_stack(3)  # no features, no residual: the (3,) observation
    first = train_side.reset()
    np.testing.assert_array_equal(stack.reset(np.full((1, 3), 100.0, np.float32)), first)
    np.testing.assert_array_equal(first[0], [0, 0, 0, 0, 0, 0, 100, 100, 100])
    saved = train_side.get_wrapper_state()
    for _ in range(6):
        obs, _, dones, _ = train_side.step(np.zeros((1, 1)))
        if dones[0]:  # a new episode: the evaluation resets its stack there too
            expected = stack.reset(np.full((1, 3), 100.0, np.float32))
        else:
            expected = stack.update(obs[:, -3:], dones, [{}])[0]
        np.testing.assert_array_equal(obs, expected)
    train_side.set_wrapper_state(saved)
    np.testing.assert_array_equal(train_side.stacked_obs.stacked_obs, first)
