"""The README's promises: two Quickstart commands, shared with CI, examples that run, links that resolve."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
DOCS = ROOT / "docs"
ENVIRONMENTS = (DOCS / "environments.md").read_text()
RL = (DOCS / "rl.md").read_text()
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def _flat(text: str) -> str:
    """``text`` with every run of whitespace as one space (quotes survive re-wrapping)."""
    return " ".join(text.split())


def _blocks(lang: str, text: str = README) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_quickstart_has_two_commands_and_ci_runs_the_test_one():
    quickstart = README.split("## Quickstart", 1)[1]
    commands = [line for line in _blocks("bash", quickstart)[0].splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_readme_is_short():
    assert len(README.encode()) <= 12000  # bytes: every character counted, the non-ASCII ones too


def test_fifteen_line_example_runs():
    """The example drives the arm into the wall: filtered, it stops on the 1 cm envelope; raw, it breaks limits."""
    code = _blocks("python")[0]
    assert len(code.strip().splitlines()) <= 16
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["cost"] == 0.0
    assert 0.0 <= namespace["closest"] < 0.02  # it does reach the wall's envelope (0.01 m)
    make = 'gym.make("RCC-7R-Wall-v0")'
    assert code.count(make) == 1
    raw: dict = {}
    exec(compile(code.replace(make, make[:-1] + ", safety_filter=None)"), "README.md", "exec"), raw)  # noqa: S102
    assert raw["cost"] > 0.0 and raw["closest"] < 0.0  # the same actions, the raw arm: limits broken, into the wall


def test_defaults_quoted_in_the_readme_match_the_code():
    import inspect

    import gymnasium as gym

    import rcc_gym  # noqa: F401
    from rcc_gym.control import RccFilter
    from rcc_gym.envs.arm_batch import ArmBatch
    from rcc_gym.envs.registration import MAX_EPISODE_STEPS, PAPER_FILTER_OPTIONS
    from rcc_gym.robots.specs import ARM_3R, ARM_7R, ARM_7R_WALL

    env_defaults = inspect.signature(ArmBatch).parameters  # the task's defaults, written once
    filter_defaults = inspect.signature(RccFilter).parameters
    for page in (README, ENVIRONMENTS):
        assert "0.5 m/s for the 3R, 1 m/s for the 7R" in _flat(page)
        assert "`success_radius` (2 cm)" in _flat(page) and "`success_bonus` (default 0)" in _flat(page)
        assert "300 steps per episode" in page and "`dt = 0.01 s`" in page
    assert (ARM_3R.ee_speed, ARM_7R.ee_speed, ARM_7R_WALL.ee_speed) == (0.5, 1.0, 1.0)
    assert env_defaults["success_radius"].default == 0.02 and env_defaults["success_bonus"].default == 0.0
    assert MAX_EPISODE_STEPS == 300 and env_defaults["dt"].default == 0.01
    assert "`joint_shaping` (default 0)" in ENVIRONMENTS and env_defaults["joint_shaping"].default == 0.0
    assert "`h = 10 m/s`" in README and filter_defaults["h"].default == 10.0
    wall = PAPER_FILTER_OPTIONS["7r_wall"]
    assert "`ex_max = 10³`, envelope 1 cm" in README and wall["ex_max"] == 1e3 and wall["envelope"] == 0.01
    assert wall["stop_test"] == "bound" and "provable stop bound" in README
    assert gym.spec("RCC-7R-Wall-v0").max_episode_steps == MAX_EPISODE_STEPS


def test_training_recipe_quoted_in_the_readme_is_the_file():
    """The PPO recipe docs/rl.md describes is the one `python -m train` reads."""
    pytest.importorskip("stable_baselines3")
    from rcc_gym.train.hyperparams import load_hyperparams

    recipe = _flat(RL.split("## The recipe", 1)[1].split("\n## ", 1)[0])
    assert "6 M steps, 64 envs in one batched env" in recipe and "[256, 256], γ = 0.99" in recipe
    assert "6 M steps" in README
    for env_id in ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0"):
        block = load_hyperparams("ppo", env_id)
        assert (block["n_timesteps"], block["n_envs"], block["vec_env"], block["gamma"]) == (
            6_000_000,
            64,
            "batched",
            0.99,
        )
        assert block["n_steps"] * block["n_envs"] == 4096 and 4096 // block["batch_size"] * block["n_epochs"] == 80
        assert block["env_kwargs"]["filter_kwargs"] == {"displaced": "damped_centre"}
        reach = env_id != "RCC-7R-Wall-v0"
        assert block["learning_rate"] == "lin_3e-4"
        assert block["env_kwargs"].get("success_bonus") == (1.0 if reach else 0.1)
    assert "The learning rate decays linearly from 3e-4 to 0" in recipe
    assert "1 on the reach tasks, 0.1 at the wall" in recipe
    assert 'filter_kwargs={"displaced": "damped_centre"}' in recipe


# -- "The filter alone": rcc_gym.control with arrays in, a command out -------------------------------

_ALONE_CHECK = """
import json, sys
assert worst <= 1e-9, worst
assert abs(q[0] - limits.q_max[0]) < 1e-3 and abs(q[1] - limits.q_min[1]) < 1e-3, q  # the limits were reached
print(json.dumps({"worst": float(worst), "modules": sorted(m for m in ("gymnasium", "mujoco") if m in sys.modules)}))
"""


def _run_filter_alone() -> dict:
    """The README's "filter alone" block in a fresh interpreter, then the checks above."""
    section = README.split("## The filter alone", 1)[1].split("\n## ", 1)[0]
    code = _blocks("python", section)[0]
    assert "rcc_gym.control" in code and "import rcc_gym\n" not in code
    assert len(code.strip().splitlines()) <= 20
    done = subprocess.run(
        [sys.executable, "-c", code + _ALONE_CHECK], capture_output=True, text=True, cwd=ROOT, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "max violation:" in done.stdout
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_filter_alone_example_keeps_the_limits():
    assert _run_filter_alone()["worst"] <= 1e-9


def test_filter_alone_example_needs_neither_gymnasium_nor_mujoco():
    assert _run_filter_alone()["modules"] == []


# -- links -------------------------------------------------------------------------------------------


def _anchors(text: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r"^#+ (.+)$", re.sub(r"```.*?```", "", text, flags=re.S), flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page: Path):
    text = page.read_text()
    links = re.findall(r"\]\(([^)\s]+)\)", re.sub(r"```.*?```", "", text, flags=re.S))
    assert links or page.name == "stop_bound.md"
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        path, _, anchor = link.partition("#")
        target = (page.parent / path).resolve() if path else page
        assert target.exists(), f"{page.name}: {link}"
        if anchor and target.suffix == ".md":
            assert anchor in _anchors(target.read_text()), f"{page.name}: {link}"


def test_docs_pages_describe_the_project_not_its_history():
    for page in PAGES:
        if page.name == "control_law.md":  # not this file's concern
            continue
        text = page.read_text().lower()
        for phrase in ("previously", "before the fix", "today's code", "we changed"):
            assert phrase not in text, f"{page.name}: {phrase!r}"


def test_her_recipe_described_in_the_docs_is_the_file():
    """The HER recipe docs/rl.md describes (decision rate, reward, discount, inputs, actions) is the her block."""
    pytest.importorskip("stable_baselines3")
    from rcc_gym.train.hyperparams import load_hyperparams

    recipe = _flat(RL.split("## HER: goal-conditioned", 1)[1].split("### Results", 1)[0])
    quotes = ("`action_repeat: 4`", '`reward_type="sparse"`', "γ = 0.95", "`goal_offset: true`", "100 000 decisions")
    for quoted in quotes:
        assert quoted in recipe, quoted
    assert "joint velocities on the 3R, end-effector velocities on the 7-joint arms" in recipe
    for env_id in ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0"):
        block = load_hyperparams("her", env_id)
        values = (block["action_repeat"], block["gamma"], block["goal_offset"], block["n_timesteps"])
        assert values == (4, 0.95, True, 100_000)
        assert block["env_kwargs"]["reward_type"] == "sparse"
        assert block["action_type"] == ("joint_velocity" if env_id == "RCC-3R-Reach-v0" else "operational")
