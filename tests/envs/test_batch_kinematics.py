"""The compiled kinematics of a batch equal MuJoCo's own calls: separations, end-effector Jacobians, refresh rows."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rcc_gym.robots.distance import capsule_box_into, closed_form_shapes, separations_into
from rcc_gym.robots.kinematics import DISTANCE_HORIZON, ArmKinematics, BatchKinematics
from rcc_gym.robots.mujoco_c import kinematics_address

from .helpers import WALL_ID, make

# Three hinges about x, y, z carry a capsule and a sphere past boxes of any orientation and size.
TUMBLER = """
<mujoco>
  <worldbody>
    <geom name="a" type="box" size="0.05 0.12 0.08" pos="0.3 0.1 0.2" euler="20 35 -50"/>
    <geom name="b" type="box" size="0.2 0.02 0.15" pos="-0.2 0.25 0.1" euler="-60 10 75"/>
    <geom name="c" type="box" size="0.03 0.03 0.3" pos="0.05 -0.3 0.0" euler="5 -80 30"/>
    <body name="l1">
      <joint name="j1" type="hinge" axis="1 0 0" range="-3.1 3.1"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="l2">
        <joint name="j2" type="hinge" axis="0 1 0" range="-3.1 3.1"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-3 1e-3 1e-3"/>
        <body name="l3">
          <joint name="j3" type="hinge" axis="0 0 1" range="-3.1 3.1"/>
          <geom name="rod" type="capsule" fromto="0.02 0.03 0.01 0.32 0.05 0.12" size="0.03"/>
          <geom name="ball" type="sphere" pos="-0.1 0.2 -0.05" size="0.04"/>
          <site name="tip" pos="0.32 0.05 0.12"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def tumbler() -> ArmKinematics:
    model = mujoco.MjModel.from_xml_string(TUMBLER)
    return ArmKinematics(model, "tip", (0, 1, 2), ("a", "b", "c"))


@pytest.fixture(scope="module")
def wall_kinematics() -> ArmKinematics:
    return make(WALL_ID, safety_filter=None).unwrapped.kinematics


def _configurations(kin: ArmKinematics, count: int, seed: int) -> np.ndarray:
    q_min, q_max = kin.position_limits()
    return np.random.default_rng(seed).uniform(q_min, q_max, (count, kin.n))


def _mujoco_pairs(kin: ArmKinematics, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    fromto = np.zeros((len(kin.pairs), 6))
    return kin.distances(data, fromto), fromto


@pytest.mark.parametrize("arm", ["tumbler", "wall_kinematics"])
def test_the_closed_form_separation_is_mujocos_and_defers_overlaps(arm: str, request: pytest.FixtureRequest) -> None:
    """Apart: MuJoCo's distance and closest points to rounding; overlapping: NaN, for MuJoCo's depth."""
    kin: ArmKinematics = request.getfixturevalue(arm)
    model, data = kin.model, mujoco.MjData(kin.model)
    shapes = closed_form_shapes(model, kin.pairs)
    assert shapes is not None
    apart = overlapping = 0
    ours, cuts = np.zeros(6), np.zeros(8)
    for q in _configurations(kin, 1500, seed=11):
        kin.update(data, q, jacobians=False)
        reference, fromto = _mujoco_pairs(kin, data)
        for k, (g, o) in enumerate(kin.pairs):
            got = capsule_box_into(
                data.geom_xpos[g], data.geom_xmat[g], shapes[k, 0], shapes[k, 1], data.geom_xpos[o],
                data.geom_xmat[o], shapes[k, 2:], ours, cuts,
            )  # fmt: skip
            if np.isnan(got):
                overlapping += 1
                assert reference[k] <= 1e-12
                continue
            apart += 1
            assert reference[k] >= 0.0
            assert got == pytest.approx(reference[k], abs=1e-12)
            np.testing.assert_allclose(ours, fromto[k], atol=1e-9, rtol=0.0)
    assert apart > 1000 and overlapping > 20  # both cases met


def test_separations_stop_at_the_first_overlap(tumbler: ArmKinematics) -> None:
    kin = tumbler
    data = mujoco.MjData(kin.model)
    shapes = closed_form_shapes(kin.model, kin.pairs)
    pairs = np.ascontiguousarray(kin.pairs, dtype=np.int64)
    seen = set()
    for q in _configurations(kin, 400, seed=5):
        kin.update(data, q, jacobians=False)
        reference, _ = _mujoco_pairs(kin, data)
        distance, fromto = np.zeros(len(pairs)), np.zeros((len(pairs), 6))
        ok = separations_into(data.geom_xpos, data.geom_xmat, pairs, shapes, distance, fromto)
        assert ok == bool((reference > 0.0).all())
        seen.add(ok)
        if ok:
            np.testing.assert_allclose(distance, reference, atol=1e-12, rtol=0.0)
    assert seen == {True, False}


def test_no_closed_form_for_other_geoms() -> None:
    model = mujoco.MjModel.from_xml_string(
        TUMBLER.replace('type="box" size="0.05 0.12 0.08"', 'type="sphere" size="0.1"')
    )
    kin = ArmKinematics(model, "tip", (0, 1, 2), ("a", "b"))
    assert closed_form_shapes(model, kin.pairs) is None


def test_the_c_function_is_found_on_this_install() -> None:
    """Else every refresh silently takes the slower path through the bindings."""
    assert kinematics_address() != 0


def _reference_rows(kin: ArmKinematics, qs: np.ndarray) -> dict[str, np.ndarray]:
    """Each row by MuJoCo's bindings: mj_kinematics, mj_jacSite, mj_geomDistance, the pair geometry."""
    data = mujoco.MjData(kin.model)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("x", "jac", "d", "fromto", "pjac", "normal")}
    for q in qs:
        kin.update(data, q)
        rows["x"].append(kin.ee_position(data).copy())
        rows["jac"].append(kin.ee_jacobian(data))
        obs = kin.obstacle_pairs(data)
        rows["d"].append(obs.distance)
        rows["fromto"].append(_mujoco_pairs(kin, data)[1])
        rows["pjac"].append(obs.jacobian)
        rows["normal"].append(obs.normal)
    return {k: np.array(v) for k, v in rows.items()}


@pytest.mark.parametrize("through", ["compiled", "bindings"])
@pytest.mark.parametrize("arm", ["tumbler", "wall_kinematics"])
def test_batch_refresh_equals_mujocos_calls_row_by_row(arm: str, through: str, request: pytest.FixtureRequest) -> None:
    """Every buffer of a refresh, overlapping rows included, and the forward kinematics at other rows."""
    kin: ArmKinematics = request.getfixturevalue(arm)
    qs = _configurations(kin, 300, seed=21)
    batch = BatchKinematics(kin, len(qs))
    if through == "bindings":  # as where MuJoCo's library cannot be opened
        batch._c_data = (0, *batch._c_data[1:])
        batch._c_scratch = (0, *batch._c_scratch[1:])
    batch.refresh(qs)
    ref = _reference_rows(kin, qs)
    assert (ref["d"] < 0).any(axis=1).sum() > 3  # some rows overlap: MuJoCo's depths
    np.testing.assert_allclose(batch.ee_position, ref["x"], atol=1e-12, rtol=0.0)
    np.testing.assert_allclose(batch.ee_jacobian, ref["jac"], atol=1e-12, rtol=0.0)
    np.testing.assert_allclose(batch.distance, ref["d"], atol=1e-12, rtol=0.0)
    np.testing.assert_allclose(batch._fromto, ref["fromto"], atol=1e-9, rtol=0.0)
    pairs = batch.obstacles()
    np.testing.assert_allclose(pairs.jacobian, ref["pjac"], atol=1e-9, rtol=0.0)
    np.testing.assert_allclose(pairs.normal, ref["normal"], atol=1e-9, rtol=0.0)
    np.testing.assert_allclose(batch.forward(qs[::-1]), ref["x"][::-1], atol=1e-12, rtol=0.0)
    # a refresh of some rows leaves the others as they were
    before = batch.distance.copy()
    moved = qs.copy()
    moved[[3, 7]] += 0.05
    batch.refresh(moved, np.array([3, 7]))
    changed = np.flatnonzero((batch.distance != before).any(axis=1))
    assert set(changed.tolist()) <= {3, 7} and len(changed) > 0


def test_distances_only_batches_take_the_closed_form_and_mujoco_for_overlaps(tumbler: ArmKinematics) -> None:
    qs = _configurations(tumbler, 200, seed=8)
    batch = BatchKinematics(tumbler, len(qs), jacobian=False, pair_geometry=False)
    batch.refresh(qs)
    ref = _reference_rows(tumbler, qs)
    assert (ref["d"] < 0).any()
    np.testing.assert_allclose(batch.distance, ref["d"], atol=1e-12, rtol=0.0)
    assert DISTANCE_HORIZON > np.abs(ref["d"]).max()


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", WALL_ID])
def test_the_env_data_gives_the_jacobian_of_the_state_after_steps(env_id: str) -> None:
    """What the QP baseline and the limit-seeking operator read (``kinematics.ee_jacobian(env.data)``).

    The batch's refresh runs ``mj_kinematics`` only (no ``mj_comPos``), so a Jacobian that needs more than
    the joint axes and anchors would be stale: compare with ``mj_jacSite`` on a fresh ``MjData``.
    """
    env = make(env_id)
    env.reset(seed=2)
    arm = env.unwrapped
    rng = np.random.default_rng(2)
    fresh = mujoco.MjData(arm.model)
    jacp = np.zeros((3, arm.model.nv))
    for _ in range(30):
        env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
        fresh.qpos[: arm.n] = arm.q
        mujoco.mj_forward(arm.model, fresh)
        mujoco.mj_jacSite(arm.model, fresh, jacp, None, arm.kinematics.site)
        expected = jacp[arm.kinematics.task_axes, : arm.n]
        np.testing.assert_allclose(arm.kinematics.ee_jacobian(arm.data), expected, atol=1e-12, rtol=0.0)
        np.testing.assert_allclose(arm.batch.ee_jacobian[0], expected, atol=1e-12, rtol=0.0)
