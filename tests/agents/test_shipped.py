"""Trained policies that ship with the package: the export, the card, the loading, the agent name ``pretrained``.

Two tiny models (a few hundred steps) are trained here and exported into a temporary policies directory
(``$RCC_GYM_POLICIES``): SAC with HER on the 7R wall arm through ``python -m rcc_gym.train`` (a run directory,
two control periods per action), and PPO on the 3R arm straight from stable-baselines3 (a bare ``.zip``). The
last tests check the policies of the package itself, ``rcc_gym/agents/policies``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

import rcc_gym  # noqa: E402, F401  (registers the ids)
from rcc_gym.agents import PolicyAgent, PretrainedPolicy, make_agent, pretrained  # noqa: E402
from rcc_gym.agents.shipped import (  # noqa: E402
    POLICIES_ENV,
    available,
    policies_dir,
    policy_path,
    read_card,
)
from rcc_gym.cli import main as rcc_gym_main  # noqa: E402
from rcc_gym.envs import COST_KINDS  # noqa: E402
from rcc_gym.errors import InvalidConfigError, MissingExtraError  # noqa: E402
from rcc_gym.evaluation import evaluate, run_episode, with_training_options  # noqa: E402
from rcc_gym.train.cli import main as train_main  # noqa: E402
from rcc_gym.train.export import main as export_main  # noqa: E402

PACKAGE_POLICIES = Path(rcc_gym.__file__).resolve().parent / "agents" / "policies"
SHIPPED_IDS = ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0")
"""The env ids that must ship a policy."""

WALL, REACH = "RCC-7R-Wall-v0", "RCC-3R-Reach-v0"
EPISODES, SEED = 4, 3
"""The tiny exports' card evaluation: episodes 3 .. 6."""


@pytest.fixture(scope="module")
def policies(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``root``: a policies directory with the two tiny exports; by env id, the model .zip it was exported from."""
    base = tmp_path_factory.mktemp("shipped")
    root = base / "policies"
    her = base / "her-7R-wall"
    hyperparams = ["learning_starts=310", "batch_size=64", "policy_kwargs=dict(net_arch=[256, 256])", "action_repeat=2"]
    # Filter options of its own (the wall's block has none): the card must carry them to the evaluation.
    hyperparams += ["env_kwargs={observation_type: goal, reward_type: sparse, filter_kwargs: {envelope: 0.02}}"]
    argv = ["--algo", "her", "--env", WALL, "--timesteps", "400", "--seed", "0", "--n-envs", "1", "--out", str(her)]
    argv += ["--eval-freq", "100000", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    assert train_main([*argv, "--hyperparams", *hyperparams]) == 0
    export = ["--out", str(root), "--episodes", str(EPISODES), "--seed", str(SEED)]
    assert export_main([str(her), "--env", WALL, *export]) == 0

    env = gym.make(REACH, safety_filter="rcc", action_type="joint_velocity")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    model.training_env_kwargs = {"safety_filter": "rcc", "action_type": "joint_velocity"}  # as python -m train does
    model.action_repeat = 1
    ppo = base / "ppo-3R.zip"
    model.save(ppo)
    env.close()
    assert export_main([str(ppo), "--env", REACH, *export, "--command", "PPO('MlpPolicy', env).learn(64)"]) == 0
    return {"root": root, WALL: her / "model.zip", REACH: ppo}


@pytest.fixture
def shipped_here(policies: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> Path:
    """``$RCC_GYM_POLICIES`` at the tiny exports."""
    monkeypatch.setenv(POLICIES_ENV, str(policies["root"]))
    return policies["root"]


def _observations(env_id: str, policy: PretrainedPolicy, episodes: int = 2) -> list:
    env = policy.make_env()
    env.action_space.seed(0)
    found = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=100 + i)
            for _ in range(60):  # the policy's actions and random ones: states off its own path too
                found.append(obs)
                obs, *_ = env.step(env.action_space.sample() if len(found) % 3 else policy.predict(obs)[0])
    finally:
        env.close()
    return found


@pytest.mark.parametrize("env_id", [WALL, REACH])
def test_the_exported_network_acts_as_the_full_model_bit_for_bit(policies, env_id):
    policy = pretrained(env_id, policies["root"])
    env = gym.make(env_id)
    model = PolicyAgent(env, str(policies[env_id])).model
    env.close()
    observations = _observations(env_id, policy)
    for obs in observations:
        want = model.predict(obs, deterministic=True)[0]
        got = policy.predict(obs)[0]
        assert got.dtype == want.dtype and np.array_equal(got, want)
    batch = {k: np.stack([o[k] for o in observations]) for k in observations[0]} if env_id == WALL else None
    if batch is not None:  # a batch of goal observations at once, as SB3's predict takes it
        assert np.array_equal(policy.predict(batch)[0], model.predict(batch, deterministic=True)[0])
    # Acting, each action held action_repeat periods: the same episode as the full model's PolicyAgent.
    decisions = []
    predict = policy.predict
    policy.predict = lambda obs, **kw: (decisions.append(obs), predict(obs, **kw))[1]  # type: ignore[method-assign]
    records = []
    for agent in (policy, PolicyAgent(None, str(policies[env_id]))):
        env = policy.make_env()
        records.append(run_episode(env, agent, seed=5))
        env.close()
    assert np.array_equal(records[0].v, records[1].v) and np.array_equal(records[0].q, records[1].q)
    assert policy.action_repeat == (2 if env_id == WALL else 1)
    assert len(decisions) == len(records[0].v) // policy.action_repeat == 300 // policy.action_repeat


def test_an_exported_7_joint_actor_is_small_and_the_critics_stay_behind(policies):
    card = read_card(WALL, policies["root"])
    size = policy_path(WALL, policies["root"]).stat().st_size
    assert size < 1_000_000 and size == card["policy_bytes"]
    assert card["policy_class"]["qualname"] == "Actor"  # SAC's (or TQC's, the recipe's model_class) actor alone
    assert policies[WALL].stat().st_size > 5 * size  # the full model: critics, target critics, optimizers


def test_the_card_says_what_it_is_and_records_a_real_evaluation(policies):
    card = read_card(WALL, policies["root"])
    for key in ("env_id", "algo", "policy_class", "safety_filter", "env_kwargs", "action_repeat", "training_command"):
        assert card[key] is not None, key
    kind = card["policy_class"]["module"].split(".")[1]  # sac, or tqc where the her recipe's model_class is tqc
    assert card["algo"] == f"her/{kind}" and card["safety_filter"] == "rcc" and card["action_repeat"] == 2
    metrics = json.loads((policies[WALL].parent / "metrics.json").read_text())
    trained = metrics["env_kwargs"]  # the run's gym.make options: the card keeps those an evaluation shares
    assert trained["observation_type"] == "goal" and trained["filter_kwargs"]
    assert card["env_kwargs"] == {key: trained[key] for key in ("action_type", "observation_type", "filter_kwargs")}
    assert card["training_command"].startswith("python -m rcc_gym.train --algo her --env RCC-7R-Wall-v0")
    assert "action_repeat=2" in card["training_command"]
    assert card["versions"] == metrics["versions"]
    assert card["training"]["timesteps"] == 400 == metrics["timesteps"]
    for key in ("wall_clock_s", "final_success_rate", "violating_steps_train"):
        assert card["training"][key] == metrics[key]
    assert {"rcc_gym", "stable_baselines3", "sb3_contrib", "torch", "mujoco", "numpy", "gymnasium"} <= set(
        card["evaluation"]["versions"]
    )
    evaluation = card["evaluation"]
    assert evaluation["command"] == (
        f"rcc-gym eval --env {WALL} --filter rcc --agent pretrained --episodes {EPISODES} --seed {SEED}"
    )
    assert (evaluation["episodes"], evaluation["seed"]) == (EPISODES, SEED)
    assert evaluation["actions_checked"] > 0

    # Recounted episode by episode, without rcc_gym.evaluation: the env through the trained filter, each action
    # held two periods, episode i reset with seed SEED + i.
    policy = pretrained(WALL, policies["root"])
    env = gym.make(WALL, safety_filter="rcc", **card["env_kwargs"])
    successes, violations, finals = [], dict.fromkeys(COST_KINDS, 0), []
    try:
        for i in range(EPISODES):
            obs, _ = env.reset(seed=SEED + i)
            done, step, action = False, 0, None
            while not done:
                if step % 2 == 0:
                    action = policy.policy.predict(obs, deterministic=True)[0]
                obs, _, terminated, truncated, info = env.step(action)
                done, step = terminated or truncated, step + 1
                for kind in COST_KINDS:
                    violations[kind] += int(info[f"cost_{kind}"])
            if info["is_success"]:
                successes.append(i)
            finals.append(info["distance"])
    finally:
        env.close()
    assert evaluation["successes"] == successes
    assert evaluation["success_rate"] == len(successes) / EPISODES
    assert evaluation["violations"] == violations == dict.fromkeys(COST_KINDS, 0)
    assert evaluation["mean_final_distance"] == pytest.approx(float(np.mean(finals)), abs=1e-12)


def test_a_bare_zip_needs_its_command_and_the_ppo_policy_ships_whole(policies, tmp_path, capsys):
    card = read_card(REACH, policies["root"])
    assert card["algo"] == "ppo" and card["training"] is None
    assert card["policy_class"]["qualname"] == "ActorCriticPolicy"
    assert card["training_command"] == "PPO('MlpPolicy', env).learn(64)"
    assert card["env_kwargs"] == {"action_type": "joint_velocity"}
    with pytest.raises(SystemExit) as done:
        export_main([str(policies[REACH]), "--env", REACH, "--out", str(tmp_path), "--episodes", "1"])
    assert done.value.code == 2
    assert "give the training command with --command" in capsys.readouterr().err
    assert not (tmp_path / REACH).exists()


def test_export_refuses_a_model_of_normalized_observations_and_another_envs_model(policies, tmp_path, capsys):
    model = PPO.load(policies[REACH], device="cpu")
    model.normalized_observations = True
    model.save(tmp_path / "normalized.zip")
    cases = [
        (tmp_path / "normalized.zip", REACH, "trained on normalized observations"),
        (policies[WALL].parent, "RCC-7R-Reach-v0", "was trained on RCC-7R-Wall-v0, not RCC-7R-Reach-v0"),
        (policies[REACH], WALL, "not a model of RCC-7R-Wall-v0"),
    ]
    for run, env_id, message in cases:
        with pytest.raises(SystemExit) as done:
            export_main([str(run), "--env", env_id, "--out", str(tmp_path / "out"), "--command", "x"])
        err = capsys.readouterr().err.strip().splitlines()
        assert done.value.code == 2 and message in err[-1], err
    assert available(tmp_path / "out") == []


def test_an_export_that_fails_leaves_nothing_half_written(policies, tmp_path, monkeypatch, capsys):
    import rcc_gym.train.export as export_module

    def differs(*args, **kwargs):
        raise InvalidConfigError("the exported policy acts 1 where the model acts 2")

    monkeypatch.setattr(export_module, "check_actions", differs)
    out = tmp_path / "out"
    with pytest.raises(SystemExit):
        export_main([str(policies[REACH]), "--env", REACH, "--out", str(out), "--command", "x", "--episodes", "1"])
    assert "acts 1 where the model acts 2" in capsys.readouterr().err
    assert list(out.iterdir()) == []  # neither the env's directory nor the staging one


def test_make_agent_and_evaluate_know_pretrained_by_the_envs_id(shipped_here):
    assert rcc_gym.agents.pretrained is rcc_gym.agents.shipped.pretrained  # the function, the module beside it
    card = read_card(WALL)
    env = gym.make(WALL, safety_filter="rcc", **card["env_kwargs"])
    agent = make_agent("pretrained", env)
    assert isinstance(agent, PretrainedPolicy) and agent.env_id == WALL
    env.close()
    with pytest.raises(InvalidConfigError, match="acts on observations"):  # the plain observation: not the policy's
        make_agent("pretrained", gym.make(WALL, safety_filter="rcc"))
    # The training options come from the card; the filter's only through the filter it was trained through.
    assert with_training_options("pretrained", "rcc", {}, WALL) == card["env_kwargs"]
    assert with_training_options("pretrained", "none", {}, WALL) == {
        key: card["env_kwargs"][key] for key in ("action_type", "observation_type")
    }
    merged = with_training_options("pretrained", "rcc", {"filter_kwargs": {"x": 1}}, WALL)["filter_kwargs"]
    assert merged == card["env_kwargs"]["filter_kwargs"] | {"x": 1}  # key by key over the card's
    with pytest.raises(InvalidConfigError, match="env id"):
        with_training_options("pretrained", "rcc", {})
    row = evaluate(WALL, "rcc", "pretrained", 2, SEED)
    assert [i for i, s in enumerate(row["successes"]) if s] == [i for i in card["evaluation"]["successes"] if i < 2]
    assert row["violating_steps"] == 0


def test_rcc_gym_eval_and_demo_run_the_shipped_policy(shipped_here, tmp_path, capsys):
    out = tmp_path / "eval.json"
    argv = ["eval", "--env", f"{WALL},{REACH}", "--filter", "rcc", "--agent", "pretrained", "--episodes", "2"]
    assert rcc_gym_main([*argv, "--seed", str(SEED), "--out", str(out)]) == 0
    rows = {r["env"]: r for r in json.loads(out.read_text())}
    for env_id in (WALL, REACH):
        card = read_card(env_id)
        assert rows[env_id]["agent"] == "pretrained" and rows[env_id]["episodes"] == 2
        assert rows[env_id]["successes"] == [i in card["evaluation"]["successes"] for i in range(2)]
        assert rows[env_id]["violating_steps"] == 0
    capsys.readouterr()
    assert rcc_gym_main(["demo", "--agent", "pretrained", "--steps", "80", "--seed", "2", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    algo = read_card(WALL)["algo"]
    assert f"the shipped {algo} policy (trained through rcc), episode seed 2" in " ".join(printed.split())
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    rcc = np.load(tmp_path / "demo_rcc.npz")
    assert rcc["v"].shape == (80, 7) and rcc["costs"].sum() == 0
    env = gym.make(WALL, safety_filter="rcc", **read_card(WALL)["env_kwargs"])
    env.reset(seed=2)
    assert np.array_equal(rcc["target"][0], env.unwrapped.target)  # the episode of --seed's reset
    env.close()


def test_an_env_id_without_a_policy_is_one_line_naming_those_with_one(shipped_here, tmp_path, capsys):
    assert available() == [REACH, WALL]
    with pytest.raises(InvalidConfigError) as error:
        policy_path("RCC-7R-Reach-v0")
    text = str(error.value)
    assert "\n" not in text and "'RCC-7R-Reach-v0'" in text and f"{REACH}, {WALL}" in text
    for argv in (
        ["eval", "--env", "RCC-7R-Reach-v0", "--filter", "rcc", "--agent", "pretrained", "--out", str(tmp_path / "e")],
        ["demo", "--env", "RCC-7R-Reach-v0", "--agent", "pretrained", "--out", str(tmp_path / "d")],
    ):
        with pytest.raises(SystemExit) as done:
            rcc_gym_main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert done.value.code == 2 and len(err) == 1 and f"env ids with one: {REACH}, {WALL}" in err[0], err
    assert not (tmp_path / "e").exists() and not (tmp_path / "d").exists()
    with pytest.raises(InvalidConfigError, match="no trained policy ships for 'RCC-7R-Reach-v0'"):
        make_agent("pretrained", gym.make("RCC-7R-Reach-v0"))


def test_the_card_names_only_sb3_classes_of_an_unchanged_file(policies, tmp_path, monkeypatch):
    root = tmp_path / "policies"
    shutil.copytree(policies["root"] / REACH, root / REACH)
    card_path = root / REACH / "card.json"
    card = json.loads(card_path.read_text())
    card_path.write_text(json.dumps(card | {"policy_class": {"module": "os", "qualname": "system"}}))
    with pytest.raises(InvalidConfigError, match="policy_class must be of stable_baselines3 or sb3_contrib"):
        pretrained(REACH, root)
    card_path.write_text(json.dumps(card))
    with (root / REACH / "policy.pth").open("ab") as fh:
        fh.write(b"\0")
    with pytest.raises(InvalidConfigError, match="not the file its card.json describes"):
        pretrained(REACH, root)
    monkeypatch.setitem(__import__("sys").modules, "stable_baselines3", None)  # the train extra missing
    with pytest.raises(MissingExtraError, match=r"pip install 'rcc_gym\[train\]'"):
        pretrained(REACH, policies["root"])


# -- the policies that ship with the package ---------------------------------------------------------------------


def test_every_env_id_ships_a_policy():
    """Fails until the trained policies are exported into rcc_gym/agents/policies (python -m rcc_gym.train.export)."""
    missing = [env_id for env_id in SHIPPED_IDS if env_id not in available(PACKAGE_POLICIES)]
    assert not missing, f"no shipped policy in {PACKAGE_POLICIES} for {missing}"


def test_the_shipped_policies_take_at_most_5_mb():
    files = [p for p in PACKAGE_POLICIES.rglob("*") if p.is_file()] if PACKAGE_POLICIES.is_dir() else []
    assert sum(p.stat().st_size for p in files) <= 5_000_000


def _reaches_its_published_success(env_id: str) -> None:
    """The first 10 of the card's evaluation episodes, same seeds, through the trained filter: each success kept."""
    card = read_card(env_id)
    published = card["evaluation"]
    episodes = min(10, published["episodes"])
    row = evaluate(env_id, card["safety_filter"], "pretrained", episodes, published["seed"])
    expected = [i for i in published["successes"] if i < episodes]
    solved = [i for i, success in enumerate(row["successes"]) if success]
    assert set(expected) <= set(solved), (solved, expected)  # every published success among them, episode by episode
    assert row["violations"] == dict.fromkeys(COST_KINDS, 0) and row["violating_steps"] == 0


def test_the_published_success_check_passes_on_a_fresh_export(shipped_here):
    for env_id in (WALL, REACH):
        _reaches_its_published_success(env_id)


@pytest.mark.parametrize("env_id", available(PACKAGE_POLICIES))
def test_shipped_policies_still_reach_their_published_success(env_id, monkeypatch):
    """Every policy of rcc_gym/agents/policies: its card's successes among its first 10 episodes, no violation."""
    monkeypatch.delenv(POLICIES_ENV, raising=False)
    assert policies_dir() == PACKAGE_POLICIES
    _reaches_its_published_success(env_id)
