"""A link through the wall reads as deep as it is: the signed distances are exact (MuJoCo 4.1).

The raw arm's collision counts and depths (``info["cost_collision"]``,
``info["min_obstacle_distance"]``, ``benchmarks.wall_stop_tests``, ``rcc-gym demo``)
are MuJoCo's ``mj_geomDistance`` between a link's capsule and the 2 cm wall box.
MuJoCo 4.0.1 gets a capsule that pierces the box wrong: past a depth of the
capsule's radius plus half the wall's thickness (5 cm for link 4) the distance it
returns grows again and turns positive, so that a link 10 cm into the wall reads as
clear and is not counted. MuJoCo 4.1.0 (``constraints.txt``) returns the exact
signed distance. These tests compare it with an exact computation for a capsule
whose axis crosses a box, and fail under a MuJoCo that under-reports.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from .helpers import WALL_ID, collision_pairs

# A configuration of the raw arm from benchmarks.wall_stop_tests (reckless operator): link 4 has
# gone through the wall (11.5 cm deep); MuJoCo 4.0.1 reads it as 15 mm clear.
THROUGH_THE_WALL = np.array(
    [-0.1495961848, 1.3395179992, 0.9016766309, 0.2439782208, -0.1670809989, -0.0560106848, -0.0259677968]
)


def crossing_signed_distance(data: mujoco.MjData, model: mujoco.MjModel, capsule: int, box: int) -> float:
    r"""Signed distance [m] of a capsule whose axis segment crosses a box: minus the penetration depth.

    Capsule minus box is ``P ⊕ ball(r)`` with ``P = segment ⊖ box`` a polytope that holds the
    origin; the depth is ``r`` plus the distance from the origin to P's boundary,
    ``min_u h_P(u)`` over P's facet normals: ± the box axes and ± (segment × box axis).
    ``h_P(u) = max(p₁·u, p₂·u) - c·u + Σ_i s_i·|R_i·u|``.
    """
    r, half = model.geom_size[capsule, 0], model.geom_size[capsule, 1]
    axis = data.geom_xmat[capsule].reshape(3, 3)[:, 2]
    p1, p2 = data.geom_xpos[capsule] - half * axis, data.geom_xpos[capsule] + half * axis
    centre, frame, size = data.geom_xpos[box], data.geom_xmat[box].reshape(3, 3), model.geom_size[box]
    normals = [frame[:, i] for i in range(3)]
    normals += [np.cross(axis, frame[:, i]) for i in range(3) if np.linalg.norm(np.cross(axis, frame[:, i])) > 1e-12]
    u = np.array([n / np.linalg.norm(n) for n in normals])
    u = np.concatenate([u, -u])
    support = np.maximum(u @ p1, u @ p2) - u @ centre + np.abs(u @ frame) @ size
    assert support.min() > 0.0, "the capsule's axis does not cross the box"
    return -(r + float(support.min()))


def test_a_capsule_through_the_wall_reads_its_exact_depth() -> None:
    """Link 4's capsule pushed straight through the wall of RCC-7R-Wall-v0, 1 mm at a time."""
    env_model = gym.make(WALL_ID, safety_filter=None).unwrapped.model
    wall = mujoco.mj_name2id(env_model, mujoco.mjtObj.mjOBJ_GEOM, "wall")
    link = mujoco.mj_name2id(env_model, mujoco.mjtObj.mjOBJ_GEOM, "link4")
    (t, wy, wz), (wx, _, cz) = env_model.geom_size[wall], env_model.geom_pos[wall]
    r, half = env_model.geom_size[link, :2]
    model = mujoco.MjModel.from_xml_string(
        f"""<mujoco><worldbody>
        <geom name="wall" type="box" size="{t} {wy} {wz}" pos="{wx} 0 {cz}"/>
        <body name="link" mocap="true"><geom type="capsule" fromto="{-half} 0 0 {half} 0 0" size="{r}"/></body>
        </worldbody></mujoco>"""
    )
    data = mujoco.MjData(model)
    reach = half + r + t  # the capsule's axis crosses the box while |x - wx| < half + t
    depths = []
    for x in wx + np.arange(-reach - 0.05, reach + 0.05, 0.001):
        data.mocap_pos[0] = [x, 0.0, cz]
        mujoco.mj_kinematics(model, data)
        got = mujoco.mj_geomDistance(model, data, 1, 0, 10.0, None)
        if abs(x - wx) < half + t - 1e-9:
            want = crossing_signed_distance(data, model, 1, 0)
            depths.append(want)
        else:  # in front of or behind the wall, on its normal
            want = abs(x - wx) - half - r - t
        assert got == pytest.approx(want, abs=1e-9), f"capsule centre at x = {x:.3f} m"
    assert min(depths) == pytest.approx(-(half + r + t), abs=1e-3)  # centred: 15 cm deep


def test_the_env_counts_a_link_through_the_wall() -> None:
    """The bare env at a configuration with link 4 11.5 cm through the wall counts a collision."""
    arm = gym.make(WALL_ID, safety_filter=None).unwrapped
    arm.reset(seed=0)
    arm.set_state(THROUGH_THE_WALL)
    info = arm.execute(np.zeros(arm.n))[-1]
    data = mujoco.MjData(arm.model)
    data.qpos[: arm.n] = THROUGH_THE_WALL
    mujoco.mj_kinematics(arm.model, data)
    link4 = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, "link4")
    wall = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, "wall")
    exact = crossing_signed_distance(data, arm.model, link4, wall)
    assert exact == pytest.approx(-0.115, abs=1e-3)
    assert info["cost_collision"] == 1.0
    assert info["min_obstacle_distance"] <= exact + 1e-9
    assert (link4, wall) in {tuple(p) for p in collision_pairs(arm.model)}
