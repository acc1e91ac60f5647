"""examples/third_party_arm.py: the Franka arm of Gymnasium-Robotics' kitchen scene, loaded as shipped and filtered."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from rcc_gym.errors import InvalidConfigError

from .helpers import OPERATORS, run_episodes

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "third_party_arm.py"


def _load_example() -> ModuleType:
    """examples/ is not a package: load the file itself."""
    spec = importlib.util.spec_from_file_location("third_party_arm", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("third_party_arm", module)
    spec.loader.exec_module(module)
    return module


example = _load_example()


def test_the_model_is_the_published_one_with_its_own_parts() -> None:
    """Loaded from the installed gymnasium_robotics, with defaults, meshes, actuators, a keyframe, more joints."""
    path = Path(example.kitchen_model_path())
    installed = Path(importlib.util.find_spec("gymnasium_robotics").origin).parent
    assert path.is_relative_to(installed)  # the installed package's file, not a copy in this repository
    assert not path.is_relative_to(EXAMPLE.parents[1] / "rcc_gym")
    model = mujoco.MjModel.from_xml_path(str(path))
    meshes = {int(model.geom_dataid[g]) for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH}
    assert model.nmesh > 10 and len(meshes) > 10 and model.nu >= 7 and model.nkey == 1
    names = [model.joint(j).name for j in range(model.njnt)]
    assert names[:7] == [f"robot:panda0_joint{i}" for i in range(1, 8)]
    assert model.njnt > 7 and model.jnt_type[7] == mujoco.mjtJoint.mjJNT_SLIDE  # the fingers, then the kitchen


def test_starts_at_the_keyframe() -> None:
    env = example.make_franka_env("rcc")
    arm = env.unwrapped
    model = mujoco.MjModel.from_xml_path(example.kitchen_model_path())
    targets = []
    for seed in (0, 1):
        env.reset(seed=seed)
        np.testing.assert_array_equal(arm.q, model.key_qpos[0, :7])
        np.testing.assert_array_equal(arm.v, np.zeros(7))
        targets.append(arm.target)
    assert not np.array_equal(*targets)  # the targets are still drawn
    env.close()
    random_start = example.make_franka_env("rcc", start_keyframe=None).unwrapped
    random_start.reset(seed=0)
    assert not np.allclose(random_start.q, model.key_qpos[0, :7])


@pytest.mark.parametrize("action_type", ["joint_velocity", "operational"])
@pytest.mark.parametrize("operator", ["bang_bang", "uniform"])
def test_filtered_franka_breaks_no_limit_the_raw_one_does(action_type: str, operator: str) -> None:
    """3000 steps (10 episodes from the keyframe) of one adversarial operator, filtered and raw."""
    filtered = run_episodes(example.make_franka_env("rcc", action_type=action_type), OPERATORS[operator], range(10))
    raw = run_episodes(example.make_franka_env(None, action_type=action_type), OPERATORS[operator], range(10))
    assert filtered.steps == raw.steps == 3000
    for kind in ("position", "velocity", "acceleration"):
        assert filtered.found[kind] == 0 and filtered.env_costs[kind] == 0, kind  # independent check and the env's
    assert filtered.non_finite == 0
    assert raw.found["position"] > 0 and raw.found["acceleration"] > 0
    assert raw.env_costs == raw.found  # the env counts what the independent check finds


def test_the_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert example.main(["--episodes", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5  # a header, two action types x (filtered, raw)
    for line in lines[1:]:
        action_type, name, steps, *counts = line.split()
        assert steps == "300"
        if name == "rcc":
            assert counts == ["0", "0", "0", "0"], line
        else:
            assert int(counts[0]) > 0, line


def test_arm_joints_and_start_keyframe_are_checked() -> None:
    with pytest.raises(InvalidConfigError, match="every arm joint must be a hinge"):
        example.make_franka_env("rcc", arm_joints=8)  # joint 8 is a finger's slide joint
    with pytest.raises(InvalidConfigError, match="every arm joint must be a hinge"):
        example.make_franka_env("rcc", arm_joints=None)
    for bad in (0, -1, 2.5, True, "7"):
        with pytest.raises(InvalidConfigError, match="arm_joints must be an integer >= 1 or None"):
            example.make_franka_env("rcc", arm_joints=bad)
    with pytest.raises(InvalidConfigError, match="arm_joints must be at most the model's 24 joints"):
        example.make_franka_env("rcc", arm_joints=25)
    no_key = r"start_keyframe must name a keyframe .* its keyframes are \[''\]"
    for bad in ("home", 1, -1, True, 0.0):
        with pytest.raises(InvalidConfigError, match=no_key):
            example.make_franka_env("rcc", start_keyframe=bad)


KEYED_ARM = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body>
      <joint name="j1" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
      <body pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <site name="ee" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0.5 -0.25"/>
    <key name="outside" qpos="1.5 0"/>
  </keyframe>
</mujoco>
"""


def test_start_keyframe_by_name_index_and_out_of_range(tmp_path: Path) -> None:
    path = tmp_path / "arm.xml"
    path.write_text(KEYED_ARM)
    arm = {"model_path": str(path), "task_axes": (0, 1), "velocity_limits": 1.0, "acceleration_limits": 5.0}
    env = gym.make("RCC-Arm-v0", start_keyframe="home", **arm)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.unwrapped.q, [0.5, -0.25])
    env.reset(seed=0, options={"q": [0.1, 0.2]})  # an explicit start still wins
    np.testing.assert_array_equal(env.unwrapped.q, [0.1, 0.2])
    venv = gym.make_vec("RCC-Arm-v0", 3, vectorization_mode="vector_entry_point", start_keyframe=0, **arm)
    venv.reset(seed=0)
    np.testing.assert_array_equal(venv.unwrapped.q, np.tile([0.5, -0.25], (3, 1)))
    venv.close()
    with pytest.raises(InvalidConfigError, match=r"start_keyframe 'outside': .* leaves the joint ranges"):
        gym.make("RCC-Arm-v0", start_keyframe="outside", **arm)
    with pytest.raises(InvalidConfigError, match=r"its keyframes are \['home', 'outside'\], got 'away'"):
        gym.make("RCC-Arm-v0", start_keyframe="away", **arm)
