"""ArmKinematics: Jacobians against finite differences, distances, scratch data, reach bounds."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rcc_gym.robots.kinematics import ArmKinematics, BatchKinematics

from .helpers import WALL_ID, make

EPS = 1e-6  # [rad] central-difference step; truncation error ~ EPS² · 1 m, rounding ~ 1e-16 / EPS
FD_TOL = 1e-7  # [m/rad]


@pytest.fixture(scope="module")
def wall_kinematics() -> ArmKinematics:
    return make(WALL_ID, safety_filter=None).unwrapped.kinematics


def _random_configurations(kin: ArmKinematics, rng: np.random.Generator, count: int) -> np.ndarray:
    q_min, q_max = kin.position_limits()
    return rng.uniform(q_min, q_max, size=(count, kin.n))


def _central_difference(f, q: np.ndarray) -> np.ndarray:
    """d f / d q by central differences, shape f(q).shape + (n,)."""
    columns = []
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = EPS
        columns.append((f(q + dq) - f(q - dq)) / (2 * EPS))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Reach-v0", WALL_ID])
def test_ee_jacobian_matches_finite_differences(env_id: str) -> None:
    kin = make(env_id, safety_filter=None).unwrapped.kinematics
    data = mujoco.MjData(kin.model)
    rng = np.random.default_rng(20240601)
    for q in _random_configurations(kin, rng, 20):
        kin.update(data, q)
        jac = kin.ee_jacobian(data)
        assert jac.shape == (len(kin.task_axes), kin.n)
        np.testing.assert_allclose(jac, _central_difference(kin.forward, q), atol=FD_TOL, rtol=0.0)


def test_point_jacobians_match_finite_differences(wall_kinematics: ArmKinematics) -> None:
    kin = wall_kinematics
    data = mujoco.MjData(kin.model)
    rng = np.random.default_rng(7)
    assert len(kin.pairs) > 0
    for q in _random_configurations(kin, rng, 20):
        kin.update(data, q)
        obs = kin.obstacle_pairs(data)
        assert obs.jacobian.shape == (len(kin.pairs), 3, kin.n)
        # positions_at tracks the same material points A: at q they are the closest points
        np.testing.assert_allclose(obs.positions_at(q), obs.point, atol=1e-12, rtol=0.0)
        np.testing.assert_allclose(obs.jacobian, _central_difference(obs.positions_at, q), atol=FD_TOL, rtol=0.0)
        # the distances of obstacle_pairs are those of distances(); normals are unit vectors
        np.testing.assert_array_equal(obs.distance, kin.distances(data))
        np.testing.assert_allclose(np.linalg.norm(obs.normal, axis=-1), 1.0, atol=1e-12)


def test_point_jacobian_of_a_link_ignores_the_joints_after_it(wall_kinematics: ArmKinematics) -> None:
    kin = wall_kinematics
    data = mujoco.MjData(kin.model)
    kin.update(data, np.full(kin.n, 0.3))
    obs = kin.obstacle_pairs(data)
    for i, (geom, _) in enumerate(kin.pairs):
        body = kin.model.geom_bodyid[geom]
        moving = {j for j in range(kin.n) if _moves(kin.model, j, body)}
        for j in range(kin.n):
            if j not in moving:
                np.testing.assert_array_equal(obs.jacobian[i, :, j], 0.0)
                assert kin.reach[i, j] == 0.0
            else:
                assert kin.reach[i, j] > 0.0


def _moves(model: mujoco.MjModel, joint: int, body: int) -> bool:
    """Whether ``joint`` is on the chain from the world to ``body``."""
    while body > 0:
        if model.jnt_bodyid[joint] == body:
            return True
        body = model.body_parentid[body]
    return False


# -- signed distance and normal on a tiny model -------------------------------------------

CAPSULE_OVER_BOX = """
<mujoco>
  <worldbody>
    <geom name="box" type="box" size="0.5 0.5 0.1" pos="0 0 0"/>
    <body name="link" pos="0 0 {height}">
      <joint name="pitch" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom name="capsule" type="capsule" fromto="-0.2 0 0 0.2 0 0" size="0.05"/>
      <site name="tip" pos="0.2 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize(
    ("height", "angle"),
    [(0.30, 0.0), (0.30, 0.4), (0.30, -0.7), (0.16, 0.0), (0.12, 0.0), (0.20, 0.5), (0.12, 0.3)],
)
def test_signed_distance_and_normal_capsule_box(height: float, angle: float) -> None:
    model = mujoco.MjModel.from_xml_string(CAPSULE_OVER_BOX.format(height=height))
    kin = ArmKinematics(model, "tip", (0, 1, 2), ("box",))
    assert len(kin.pairs) == 1  # the capsule is the only moving collision geom
    data = mujoco.MjData(model)
    kin.update(data, np.array([angle]))
    # the box top is z = 0.1; the lowest capsule point is an end-sphere centre 0.2·|sin| lower, minus r
    expected = height - 0.2 * abs(np.sin(angle)) - 0.05 - 0.1
    obs = kin.obstacle_pairs(data)
    assert obs.distance[0] == pytest.approx(expected, abs=1e-9)
    assert np.sign(obs.distance[0]) == np.sign(expected)
    # n points from the link toward the obstacle, apart or overlapping: straight down
    np.testing.assert_allclose(obs.normal[0], [0.0, 0.0, -1.0], atol=1e-9)
    # A is on the capsule's surface (apart) / its deepest point (overlapping), below its axis
    assert obs.point[0, 2] < height
    # moving A along -n (up) increases the distance: J_A·v and d agree in sign convention
    row = obs.normal[0] @ obs.jacobian[0]
    up = np.array([-np.sign(angle)]) if angle else None
    if up is not None:
        kin.update(data, np.array([angle]) + 1e-4 * up)
        assert kin.distances(data)[0] > obs.distance[0]
        assert (row @ up) < 0.0


def test_distances_overlapping_and_apart_differ_in_sign() -> None:
    apart = mujoco.MjModel.from_xml_string(CAPSULE_OVER_BOX.format(height=0.3))
    overlap = mujoco.MjModel.from_xml_string(CAPSULE_OVER_BOX.format(height=0.12))
    d = []
    for model in (apart, overlap):
        kin = ArmKinematics(model, "tip", (0, 1, 2), ("box",))
        data = mujoco.MjData(model)
        kin.update(data, np.zeros(1))
        d.append(kin.distances(data)[0])
    assert d[0] == pytest.approx(0.15) and d[1] == pytest.approx(-0.03)


# -- scratch data --------------------------------------------------------------------------


def test_forward_does_not_touch_the_env_data() -> None:
    env = make(WALL_ID)
    env.reset(seed=3)
    arm = env.unwrapped
    before = {
        "qpos": arm.data.qpos.copy(),
        "xpos": arm.data.xpos.copy(),
        "site_xpos": arm.data.site_xpos.copy(),
        "geom_xpos": arm.data.geom_xpos.copy(),
    }
    ee = arm.ee_position
    other = arm.q + 0.5
    x_other = arm.kinematics.forward(other)
    assert not np.allclose(x_other, ee)  # forward really evaluated another configuration
    obs = arm.kinematics.obstacle_pairs(arm.data)
    obs.positions_at(other)
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(arm.data, key), value, err_msg=key)
    np.testing.assert_array_equal(arm.ee_position, ee)
    # and the next step starts from the env's own state
    env.step(np.zeros(env.action_space.shape, np.float32))
    np.testing.assert_allclose(arm.data.qpos[: arm.n], arm.q, atol=0.0)


# -- reach bounds ----------------------------------------------------------------------------


def _capsule_surface_points(model: mujoco.MjModel, geom: int, rng: np.random.Generator, count: int) -> np.ndarray:
    """Points on a capsule's surface in its geom frame: cylinder and both end spheres."""
    radius, half = model.geom_size[geom, 0], model.geom_size[geom, 1]
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    z = rng.uniform(-half, half, count)
    cylinder = np.column_stack([radius * direction[:, :2] / np.linalg.norm(direction[:, :2], axis=1)[:, None], z])
    caps = radius * direction + np.sign(direction[:, 2:3]) * np.array([0.0, 0.0, half])
    return np.concatenate([cylinder, caps])


def _world(data: mujoco.MjData, geom: int, local: np.ndarray) -> np.ndarray:
    return data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T


def test_reach_bounds_the_motion_of_every_link_point(wall_kinematics: ArmKinematics) -> None:
    kin = wall_kinematics
    model = kin.model
    rng = np.random.default_rng(99)
    data, moved = mujoco.MjData(model), mujoco.MjData(model)
    assert np.all(model.geom_type[kin.pairs[:, 0]] == mujoco.mjtGeom.mjGEOM_CAPSULE)
    worst = 0.0
    for q in _random_configurations(kin, rng, 30):
        for scale in (1e-3, 1e-2, 0.2):
            dq = rng.uniform(-scale, scale, kin.n)
            kin.update(data, q)
            kin.update(moved, q + dq)
            for i, (geom, _) in enumerate(kin.pairs):
                local = _capsule_surface_points(model, geom, rng, 100)
                displacement = np.linalg.norm(_world(moved, geom, local) - _world(data, geom, local), axis=1)
                bound = kin.reach[i] @ np.abs(dq)
                assert displacement.max() <= bound + 1e-12
                worst = max(worst, displacement.max() / bound)
    # the bound is not vacuous: some point moves by a fair share of it
    assert worst > 0.3


def test_reach_bounds_the_distance_to_each_joint_axis(wall_kinematics: ArmKinematics) -> None:
    kin = wall_kinematics
    model = kin.model
    rng = np.random.default_rng(5)
    data = mujoco.MjData(model)
    for q in _random_configurations(kin, rng, 30):
        kin.update(data, q)
        for i, (geom, _) in enumerate(kin.pairs):
            points = _world(data, geom, _capsule_surface_points(model, geom, rng, 100))
            for j in range(kin.n):
                if kin.reach[i, j] == 0.0:
                    continue
                rel = points - data.xanchor[j]
                along = rel @ data.xaxis[j]
                distance = np.linalg.norm(rel - along[:, None] * data.xaxis[j], axis=1)
                assert distance.max() <= kin.reach[i, j] + 1e-12


def _mj_jac_of_pairs(kin: ArmKinematics, data: mujoco.MjData, points: np.ndarray) -> np.ndarray:
    """MuJoCo's own ``mj_jac`` at each pair's closest point (needs ``mj_comPos``), the arm's columns."""
    mujoco.mj_comPos(kin.model, data)
    out = np.empty((len(kin.pairs), 3, kin.n))
    full = np.zeros((3, kin.model.nv))
    for i, (geom, _) in enumerate(kin.pairs):
        mujoco.mj_jac(kin.model, data, full, None, points[i], kin.model.geom_bodyid[geom])
        out[i] = full[:, : kin.n]
    return out


def test_compiled_pair_jacobians_equal_mujocos_mj_jac(wall_kinematics: ArmKinematics) -> None:
    """The pairs' Jacobians (axis × (A − anchor) per hinge, one compiled pass) are MuJoCo's, single and batched."""
    kin = wall_kinematics
    data = mujoco.MjData(kin.model)
    rng = np.random.default_rng(3)
    qs = _random_configurations(kin, rng, 12)
    for q in qs:
        kin.update(data, q, jacobians=False)  # no mj_comPos: the compiled pass needs only mj_kinematics
        obs = kin.obstacle_pairs(data)
        np.testing.assert_allclose(obs.jacobian, _mj_jac_of_pairs(kin, data, obs.point), atol=1e-12, rtol=0.0)
    batch = BatchKinematics(kin, len(qs), jacobian=False, pair_geometry=True)
    batch.refresh(qs)
    pairs = batch.obstacles()
    for i, q in enumerate(qs):
        kin.update(data, q, jacobians=False)
        np.testing.assert_allclose(pairs.jacobian[i], _mj_jac_of_pairs(kin, data, pairs.point[i]), atol=1e-12)
        np.testing.assert_allclose(pairs.positions_at(qs)[i], pairs.point[i], atol=1e-12)  # the body-frame points


def test_compiled_pair_jacobians_equal_mj_jac_on_a_model_with_held_joints() -> None:
    """The Franka of Gymnasium-Robotics' kitchen: finger and scene joints after the arm's seven, held at qpos0."""
    from .test_third_party_arm import example

    kw = example.franka_kwargs()
    model = mujoco.MjModel.from_xml_path(kw["model_path"])
    kin = ArmKinematics(model, kw["ee_site"], obstacle_geoms=("floor",), arm_joints=kw["arm_joints"])
    assert kin.model.nv > kin.n and len(kin.pairs) > 0
    data = mujoco.MjData(kin.model)
    for q in _random_configurations(kin, np.random.default_rng(4), 6):
        kin.update(data, q, jacobians=False)
        obs = kin.obstacle_pairs(data)
        np.testing.assert_allclose(obs.jacobian, _mj_jac_of_pairs(kin, data, obs.point), atol=1e-12, rtol=0.0)


@pytest.mark.parametrize("safety_filter", ["qp", "rcc", None])
def test_env_obstacle_pairs_are_those_of_the_state_for_every_action_type(safety_filter: str | None) -> None:
    """``env.obstacle_pairs()`` (what the QP baseline reads) has the Jacobians of the current state.

    A joint-velocity env computes no end-effector Jacobian, so nothing else refreshes what ``mj_jac``
    would need; the pairs' Jacobians must not depend on it.
    """
    env = make(WALL_ID, safety_filter=safety_filter, action_type="joint_velocity")
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(40):
        env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
    arm = env.unwrapped
    obs = arm.obstacle_pairs()
    data = mujoco.MjData(arm.model)
    arm.kinematics.update(data, arm.q)
    np.testing.assert_allclose(obs.jacobian, _mj_jac_of_pairs(arm.kinematics, data, obs.point), atol=1e-12)
    np.testing.assert_allclose(obs.distance, arm.kinematics.distances(data), atol=1e-12)
