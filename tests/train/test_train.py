"""Smoke tests of `python -m train`: both algorithms, the violation counter, evaluation, plot, hyperparameters."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO, SAC  # noqa: E402
from torch import nn  # noqa: E402

from rcc_gym.envs import COST_KINDS  # noqa: E402
from rcc_gym.evaluation import evaluate_policy_with_costs  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.hyperparams import (  # noqa: E402
    HyperparamsError,
    load_hyperparams,
    parse_overrides,
    parse_policy_kwargs,
    to_algo_kwargs,
)
from rcc_gym.train.plot import main as plot_main  # noqa: E402

ENV = "RCC-3R-Reach-v0"
TIMESTEPS = 512
# Small and fast: tiny nets, short rollouts, few gradient steps, one-episode evaluations.
FAST = {
    "ppo": ["n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2"],
    "sac": ["learning_starts=256", "batch_size=64", "buffer_size=2000"],
}
METRIC_KEYS = {
    "env",
    "algo",
    "safety_filter",
    "seed",
    "timesteps",
    "wall_clock_s",
    "final_success_rate",
    "mean_final_distance",
    "violations_train",
    "violations_eval",
}
RUNS = [(algo, f) for algo in ("ppo", "sac") for f in ("rcc", "none")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """Train each (algo, filter) once for the module, on the same budget and seed."""
    out = {}
    for algo, filt in RUNS:
        d = tmp_path_factory.mktemp(f"{algo}-{filt}")
        argv = ["--algo", algo, "--env", ENV, "--safety-filter", filt, "--timesteps", str(TIMESTEPS), "--seed", "0"]
        argv += ["--out", str(d), "--eval-freq", "256", "--eval-episodes", "1", "--final-eval-episodes", "2"]
        argv += ["--checkpoint-freq", "256", "--no-progress-bar"]
        argv += ["--hyperparams", "policy_kwargs=dict(net_arch=[32, 32])", *FAST[algo]]
        assert main(argv) == 0
        out[(algo, filt)] = d
    return out


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_smoke_run_writes_model_and_metrics(runs: dict[tuple[str, str], Path], algo: str) -> None:
    d = runs[(algo, "rcc")]
    metrics = json.loads((d / "metrics.json").read_text())
    assert METRIC_KEYS <= set(metrics)
    assert (metrics["env"], metrics["algo"], metrics["safety_filter"], metrics["seed"]) == (ENV, algo, "rcc", 0)
    assert metrics["timesteps"] >= TIMESTEPS
    assert set(metrics["violations_train"]) == set(COST_KINDS) == set(metrics["violations_eval"])
    assert 0.0 <= metrics["final_success_rate"] <= 1.0
    assert metrics["mean_final_distance"] > 0.0
    # Every step of every env was counted (PPO runs 2 envs).
    assert metrics["train_steps_counted"] == metrics["timesteps"]

    model = {"ppo": PPO, "sac": SAC}[algo].load(d / "model.zip", device="cpu")
    assert model.num_timesteps == metrics["timesteps"]
    action, _ = model.predict(np.zeros(model.observation_space.shape, np.float32), deterministic=True)
    assert action.shape == model.action_space.shape

    lines = [json.loads(line) for line in (d / "evaluations.jsonl").read_text().splitlines()]
    assert [rec["timesteps"] for rec in lines[:2]] == [0, 256]
    assert lines[-1]["final"] and lines[-1]["episodes"] == 2
    assert all(set(rec["violations_eval"]) == set(COST_KINDS) for rec in lines)
    assert sorted(p.name for p in (d / "checkpoints").iterdir())[:1] == [f"{algo}_256_steps.zip"]
    assert list((d / "tb").glob("events.out.tfevents.*"))
    assert (d / "best_model.zip").is_file() and (d / "config.yml").is_file()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_violation_counter_counts_without_filter_and_not_with_it(runs: dict[tuple[str, str], Path], algo: str) -> None:
    raw = json.loads((runs[(algo, "none")] / "metrics.json").read_text())
    safe = json.loads((runs[(algo, "rcc")] / "metrics.json").read_text())
    assert raw["timesteps"] == safe["timesteps"]
    # A near-random policy on the raw arm breaks the acceleration (and velocity) limits at once.
    assert sum(raw["violations_train"].values()) > 0
    assert raw["violations_train"]["acceleration"] > 0
    assert raw["violating_steps_train"] <= raw["timesteps"]
    assert sum(safe["violations_train"].values()) == 0
    assert sum(safe["violations_eval"].values()) == 0


def test_evaluations_log_cumulative_train_violations(runs: dict[tuple[str, str], Path]) -> None:
    lines = [json.loads(line) for line in (runs[("ppo", "none")] / "evaluations.jsonl").read_text().splitlines()]
    totals = [sum(rec["violations_train"].values()) for rec in lines]
    assert totals[0] == 0 and totals == sorted(totals) and totals[-1] > 0


def test_plot_writes_png(runs: dict[tuple[str, str], Path], tmp_path: Path) -> None:
    out = tmp_path / "curves.png"
    assert plot_main([*(str(d) for d in runs.values()), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_refuses_to_overwrite_a_run(runs: dict[tuple[str, str], Path]) -> None:
    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "64", "--out", str(runs[("ppo", "rcc")])]
    with pytest.raises(SystemExit):
        main(argv)


class _TowardTarget:
    """Scripted operational policy: move the end effector toward the target (last m obs entries)."""

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.clip(10.0 * obs[-2:], -1.0, 1.0).astype(np.float32), None


def test_evaluate_policy_with_costs_is_seeded_and_counts() -> None:
    a = evaluate_policy_with_costs(_TowardTarget(), ENV, 2, seed=3, safety_filter="none")
    b = evaluate_policy_with_costs(_TowardTarget(), ENV, 2, seed=3, safety_filter="none")
    assert a == b
    assert a["episodes"] == 2 and a["steps"] == 600
    assert set(a["violations"]) == set(COST_KINDS)
    assert a["mean_final_distance"] < 0.05  # the scripted policy reaches
    assert sum(a["violations"].values()) > 0  # a gain-10 controller breaks the raw arm's limits
    # the paper's scaling: with SNS (the default) the task is scaled inside the redistribution and p stays 1
    safe = evaluate_policy_with_costs(
        _TowardTarget(), ENV, 2, seed=3, safety_filter="rcc", filter_kwargs={"redundancy": "scaling"}
    )
    assert sum(safe["violations"].values()) == 0
    assert a["mean_filter_p"] is None and 0.0 < safe["mean_filter_p"] < 1.0  # the filter scaled some steps
    for r in (a, safe):
        assert len(r["successes"]) == 2 and r["success_rate"] == sum(r["successes"]) / 2


class _Constant:
    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.action, None


def test_misses_at_a_limit_counts_failed_episodes_that_end_at_a_joint_limit() -> None:
    jv = {"safety_filter": "rcc", "action_type": "joint_velocity"}
    pushed = evaluate_policy_with_costs(_Constant(np.ones(3, np.float32)), ENV, 3, seed=0, **jv)
    assert pushed["success_rate"] == 0.0 and pushed["misses_at_a_limit"] == 3  # every joint ends on q_max
    still = evaluate_policy_with_costs(_Constant(np.zeros(3, np.float32)), ENV, 3, seed=0, **jv)
    assert still["success_rate"] == 0.0 and still["misses_at_a_limit"] == 0  # at rest inside the ranges


def test_hyperparams_file_has_every_env_and_algo() -> None:
    from rcc_gym.envs import ENV_IDS

    for algo, cls in (("ppo", PPO), ("sac", SAC)):
        for env_id in ENV_IDS[:3]:
            kwargs = to_algo_kwargs(cls, load_hyperparams(algo, env_id))
            assert isinstance(kwargs["policy_kwargs"], dict)
            assert kwargs["gamma"] == {"ppo": 0.99, "sac": 0.98}[algo]


def test_hyperparams_overrides_and_notation() -> None:
    over = parse_overrides(["learning_rate=lin_1e-3", "policy_kwargs=dict(net_arch=[8, 8], activation_fn=nn.Tanh)"])
    block = load_hyperparams("ppo", ENV, overrides=over | {"batch_size": 32})
    kwargs = to_algo_kwargs(PPO, block)
    assert kwargs["batch_size"] == 32
    assert kwargs["learning_rate"](1.0) == pytest.approx(1e-3) and kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    assert kwargs["policy_kwargs"] == {"net_arch": [8, 8], "activation_fn": nn.Tanh}
    assert parse_policy_kwargs({"activation_fn": "nn.ReLU"}) == {"activation_fn": nn.ReLU}


@pytest.mark.parametrize("bad", ["__import__('os').system('true')", "dict(x=open('f'))", "nn.functional", "[1, 2]"])
def test_policy_kwargs_strings_are_parsed_not_evaluated(bad: str) -> None:
    with pytest.raises(HyperparamsError):
        parse_policy_kwargs(bad)


def test_unknown_hyperparameter_and_env_are_named() -> None:
    with pytest.raises(HyperparamsError, match="n_stepz"):
        to_algo_kwargs(PPO, load_hyperparams("ppo", ENV, overrides={"n_stepz": 8}))
    with pytest.raises(HyperparamsError, match="RCC-Arm-v0"):
        load_hyperparams("bc", "RCC-Arm-v0")  # ppo, sac and her have a block for your own arm; bc has none
    with pytest.raises(HyperparamsError, match="key=value"):
        parse_overrides(["gamma"])


@pytest.mark.parametrize(
    ("extra", "repeat"),
    [(["action_repeat=4"], 4), (["vec_env=batched", "n_envs=4"], 1)],
    ids=["action_repeat", "batched"],
)
def test_action_repeat_and_batched_env_count_every_control_step(tmp_path: Path, extra: list[str], repeat: int) -> None:
    """Unfiltered random exploration: violations counted over every control period, also behind the options."""
    argv = ["--algo", "sac", "--env", ENV, "--safety-filter", "none", "--timesteps", "400", "--seed", "0"]
    argv += ["--out", str(tmp_path), "--eval-freq", "400", "--eval-episodes", "1", "--final-eval-episodes", "1"]
    argv += ["--no-progress-bar", "--hyperparams", "policy_kwargs=dict(net_arch=[32, 32])", *FAST["sac"], *extra]
    assert main(argv) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["action_repeat"] == repeat
    assert metrics["control_steps_train"] == metrics["timesteps"] * repeat
    assert 0 < metrics["violating_steps_train"] <= metrics["control_steps_train"]
    assert metrics["final_eval"]["steps"] == 300  # one episode of 3 s, counted in control periods
    model = SAC.load(tmp_path / "model.zip", device="cpu")
    assert getattr(model, "action_repeat", 1) == repeat  # PolicyAgent reads it back


def test_policy_agent_holds_actions_as_trained(tmp_path: Path) -> None:
    import gymnasium as gym

    from rcc_gym.agents import PolicyAgent

    env = gym.make(ENV)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu")
    model.action_repeat = 3
    model.save(tmp_path / "m")
    agent = PolicyAgent(env, str(tmp_path / "m.zip"))
    calls = []
    predict = agent.model.predict
    agent.model.predict = lambda obs, **kw: (calls.append(1), predict(obs, **kw))[1]
    obs, _ = env.reset(seed=0)
    actions = [agent(obs + i) for i in range(7)]  # a new observation every call
    assert len(calls) == 3  # asked at calls 0, 3 and 6
    np.testing.assert_array_equal(actions[0], actions[2])
    agent.reset()
    agent(obs)
    assert len(calls) == 4  # a new episode asks again


@pytest.mark.parametrize(
    "bad", [["vec_env=subproc"], ["vec_env=batched", "action_repeat=2"], ["action_repeat=0"], ["action_repeat=2.5"]]
)
def test_bad_vec_env_or_action_repeat_is_named(tmp_path: Path, capsys: pytest.CaptureFixture, bad: list[str]) -> None:
    argv = ["--algo", "sac", "--env", ENV, "--timesteps", "10", "--out", str(tmp_path), "--no-progress-bar"]
    with pytest.raises(SystemExit):
        main([*argv, "--hyperparams", *bad])
    assert bad[-1].split("=")[0] in capsys.readouterr().err
    assert not (tmp_path / "config.yml").exists()  # rejected before anything is written


def test_reach_ceiling_runs_the_controller_through_the_chosen_filter(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks import reach_ceiling
    from benchmarks.reach_ceiling import main as ceiling_main

    seen: list[dict] = []

    def recording(*args, **kwargs):  # the real evaluation, with its env arguments noted
        seen.append(kwargs)
        return evaluate_policy_with_costs(*args, **kwargs)

    monkeypatch.setattr(reach_ceiling, "evaluate_policy_with_costs", recording)
    ceiling_main(["--env", "RCC-7R-Reach-v0", "--episodes", "3", "--displaced", "damped_centre"])
    assert [kw.get("filter_kwargs") for kw in seen] == [{"displaced": "damped_centre"}, None]  # rcc, then raw
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines() if line.startswith("| RCC-")]
    by_filter = {row[3].strip(): row for row in rows}
    assert set(by_filter) == {"rcc", "none"}
    assert by_filter["rcc"][6].strip() == "0"  # steps with a violation, through the filter
    with pytest.raises(SystemExit):
        ceiling_main(["--displaced", "middle"])


def test_normalized_run_carries_its_observation_scaling_and_filter_options(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``normalize`` trains behind VecNormalize; the .zip alone replays the policy as trained."""
    import gymnasium as gym

    from rcc_gym.agents import PolicyAgent, training_env_options

    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "512", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "512", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    argv += ["--hyperparams", "policy_kwargs=dict(net_arch=[32, 32])", *FAST["ppo"], "normalize=true"]
    argv += ["env_kwargs={'filter_kwargs': {'displaced': 'damped_centre'}}"]
    assert main(argv) == 0
    model = PPO.load(tmp_path / "model.zip", device="cpu")
    normalizer = model.observation_normalizer
    assert model.normalized_observations
    assert np.all(normalizer.rms.var > 0) and np.any(np.abs(normalizer.rms.mean) > 1e-3)  # of the training steps
    env = gym.make(ENV)
    obs, _ = env.reset(seed=0)
    agent = PolicyAgent(env, str(tmp_path / "model.zip"))
    expected, _ = model.predict(normalizer(obs), deterministic=True)
    np.testing.assert_array_equal(agent(obs), expected)
    unscaled, _ = model.predict(obs, deterministic=True)
    assert not np.allclose(expected, unscaled)  # the scaling matters: replaying without it is another policy
    del agent.model.observation_normalizer  # as when SB3 cannot unpickle it: an error, not raw observations
    agent.reset()
    from rcc_gym.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="observation_normalizer"):
        agent(obs)
    assert training_env_options(str(tmp_path / "model.zip"), "rcc") == {
        "action_type": "operational",
        "filter_kwargs": {"displaced": "damped_centre"},
    }
    assert training_env_options(str(tmp_path / "model.zip"), "clip") == {"action_type": "operational"}
    from rcc_gym import evaluation

    made: list[dict] = []
    real_make = evaluation.gym.make
    monkeypatch.setattr(evaluation.gym, "make", lambda *a, **kw: (made.append(kw), real_make(*a, **kw))[1])
    loads: list[str] = []
    real_agent = evaluation.make_agent

    def counted(name: str, *args, **kwargs):
        loads.append(name)
        return real_agent(name, *args, **kwargs)

    monkeypatch.setattr(evaluation, "make_agent", counted)
    row = evaluation.evaluate(ENV, "rcc", str(tmp_path / "model.zip"), 2, filter_kwargs={"h": 5.0})
    assert made[0]["filter_kwargs"] == {"displaced": "damped_centre", "h": 5.0}  # merged key by key
    assert loads == [str(tmp_path / "model.zip")] and row["episodes"] == 2  # the policy is loaded once


def test_training_env_options_of_a_file_that_is_no_model_is_a_clear_error(tmp_path: Path) -> None:
    from rcc_gym.agents import training_env_options
    from rcc_gym.errors import InvalidConfigError

    bogus = tmp_path / "notes.zip"
    bogus.write_text("not an archive")
    with pytest.raises(InvalidConfigError, match="notes.zip.*not a stable-baselines3 model archive"):
        training_env_options(str(bogus), "rcc")


@pytest.mark.parametrize(
    "bad",
    [
        "normalize=3",
        "normalize=dict(norm_obz=True)",
        "normalize={gamma: 0.5}",
        "normalize=dict(norm_obs=yes)",
        "normalize={norm_obs: 'no'}",
        "normalize=dict(clip_obs=nn.ReLU)",
        "normalize={training: false}",
    ],
)
def test_bad_normalize_is_named(tmp_path: Path, capsys: pytest.CaptureFixture, bad: str) -> None:
    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "10", "--out", str(tmp_path), "--no-progress-bar"]
    with pytest.raises(SystemExit):
        main([*argv, "--hyperparams", bad])
    assert "normalize" in capsys.readouterr().err
    assert not (tmp_path / "config.yml").exists()


def test_joint_space_oracle_reaches_through_the_filter() -> None:
    """A joint-space path exists and the filter lets it through; the oracle needs joint-velocity actions."""
    import gymnasium as gym

    from benchmarks.reach_ceiling import JointSpaceOracle, joint_space_ceiling
    from rcc_gym.errors import InvalidConfigError

    r = joint_space_ceiling("RCC-3R-Reach-v0", 3, 3.0)
    assert r["success_rate"] == 1.0 and r["violating_steps"] == 0 and r["mean_filter_p"] is not None
    with pytest.raises(InvalidConfigError, match="action_type"):
        JointSpaceOracle(gym.make("RCC-3R-Reach-v0"), 3.0)


def test_reach_ceiling_compares_a_policy_under_its_training_filter(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks import reach_ceiling

    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "256", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "256", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    argv += ["--hyperparams", "policy_kwargs=dict(net_arch=[8])", *FAST["ppo"]]
    argv += ["env_kwargs={'filter_kwargs': {'displaced': 'max_deceleration'}}"]
    assert main(argv) == 0
    seen: list[dict] = []

    def recording(*args, **kwargs):
        seen.append(kwargs)
        return evaluate_policy_with_costs(*args, **kwargs)

    monkeypatch.setattr(reach_ceiling, "evaluate_policy_with_costs", recording)
    reach_ceiling.main(["--env", ENV, "--episodes", "2", "--policy", str(tmp_path / "model.zip")])
    # controller through rcc, controller raw, the policy: the two rcc rows under the training run's options
    trained = {"displaced": "max_deceleration"}
    assert [kw.get("filter_kwargs") for kw in seen] == [trained, None, trained]
    assert seen[-1]["action_type"] == "operational"
    assert "episodes solved by both" in capsys.readouterr().out


def test_observation_normalizer_is_vecnormalize_s_scaling() -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from rcc_gym.agents.normalization import ObservationNormalizer
    from rcc_gym.envs.sb3 import make_sb3_vec_env

    venv = VecNormalize(make_sb3_vec_env(ENV, 4, seed=0), clip_obs=2.0)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):  # statistics of some random steps
        obs, *_ = venv.step(rng.uniform(-1, 1, (4, 2)).astype(np.float32))
    raw = venv.get_original_obs()
    scale = ObservationNormalizer(venv.obs_rms, venv.clip_obs, venv.epsilon)
    np.testing.assert_allclose(scale(raw), venv.normalize_obs(raw), rtol=1e-6, atol=1e-6)
    venv.close()


def test_ppo_trains_through_the_filter_on_the_servo_driven_arm(tmp_path: Path) -> None:
    """The dynamic mode under PPO's exploration: every training step of the measured arm within its limits."""
    argv = ["--algo", "ppo", "--env", "RCC-7R-Wall-v0", "--timesteps", "256", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "256", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    argv += ["--hyperparams", "policy_kwargs=dict(net_arch=[32, 32])", *FAST["ppo"]]
    argv += ["env_kwargs={dynamics: servo, servo_bandwidth: 10.0}"]
    assert main(argv) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["control_steps_train"] >= 256
    assert metrics["violating_steps_train"] == 0
    assert metrics["final_eval"]["steps"] == 300


# -- your own arm (RCC-Arm-v0): --env-kwargs and the default recipe ---------------------------------


def _arm() -> dict:
    """tests/envs/helpers.py's CUSTOM_ARM (RCC-Arm-v0 from the package's 3R asset) as JSON gives it: lists."""
    from importlib import resources

    return {
        "model_path": str(resources.files("rcc_gym") / "assets" / "arm3r.xml"),
        "ee_site": "ee",
        "task_axes": [0, 1],
        "velocity_limits": [[-1.0, -1.0, -1.5], [1.0, 1.0, 1.5]],
        "acceleration_limits": [-5.0, 5.0],
    }


def test_ppo_trains_your_own_arm_through_env_kwargs(tmp_path: Path) -> None:
    """The RCC-Arm-v0 block, --env-kwargs over its env_kwargs (filter_kwargs key by key), a tiny budget."""
    arm = _arm() | {"filter_kwargs": {"envelope": 0.02}}
    argv = ["--algo", "ppo", "--env", "RCC-Arm-v0", "--timesteps", "128", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "128", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    argv += ["--hyperparams", "policy_kwargs=dict(net_arch=[32, 32])", *FAST["ppo"], "--env-kwargs", json.dumps(arm)]
    assert main(argv) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    used = metrics["env_kwargs"]
    assert used["model_path"] == arm["model_path"] and used["task_axes"] == [0, 1]
    assert used["success_bonus"] == 1.0  # the block's, kept
    assert used["filter_kwargs"] == {"displaced": "damped_centre", "envelope": 0.02}  # merged key by key
    assert metrics["control_steps_train"] >= 128 and metrics["violating_steps_train"] == 0
    assert metrics["final_eval"]["steps"] == 300
    import gymnasium as gym

    pairs = {k: tuple(arm[k]) for k in ("velocity_limits", "acceleration_limits")}  # (lower, upper), as parsed
    env = gym.make("RCC-Arm-v0", **(arm | pairs))
    model = PPO.load(tmp_path / "model.zip", device="cpu")
    assert model.observation_space.shape == env.observation_space.shape  # trained on that arm
    env.close()


def test_your_own_arm_has_the_3r_recipe_for_ppo_and_sac() -> None:
    for algo in ("ppo", "sac"):
        assert load_hyperparams(algo, "RCC-Arm-v0") == load_hyperparams(algo, "RCC-3R-Reach-v0")


@pytest.mark.parametrize(
    ("value", "named"),
    [
        ('{"model_path": 3', "not JSON"),
        ('["model_path"]', "JSON object"),
        ('{"action_type": "hybrid"}', "--action-type"),
        (None, "model_path"),  # RCC-Arm-v0 without the arm
        ('{"model_path": "no/such/arm.xml", "velocity_limits": 1.0, "acceleration_limits": 5.0}', "cannot load"),
    ],
    ids=["not-json", "not-an-object", "reserved", "no-arm", "no-file"],
)
def test_bad_env_kwargs_are_named_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture, value: str | None, named: str
) -> None:
    argv = ["--algo", "sac", "--env", "RCC-Arm-v0", "--timesteps", "10", "--out", str(tmp_path), "--no-progress-bar"]
    with pytest.raises(SystemExit) as exit_:
        main(argv + ([] if value is None else ["--env-kwargs", value]))
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--env-kwargs" in err and named in err and "Traceback" not in err, err
    assert "unrecognized arguments" not in err
    assert not any(tmp_path.iterdir())  # rejected before anything is written
    if named in ("not JSON", "JSON object", "--action-type"):  # the JSON itself: one line, no usage
        assert err.count("\n") == 1 and err.startswith("python -m rcc_gym.train: error: --env-kwargs"), err
