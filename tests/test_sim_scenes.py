"""Generated scenes and episodes (gamma.sim.scenes)."""

import mujoco
import numpy as np
import pytest

from gamma.sim.model import build_model
from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import SceneConfig, generate_episode, point_rect_distance
from gamma.sim.scenes.objects import OBJECT_KINDS, OBJECT_MAX_SIZE, OBJECT_MIN_SIZE, make_parts
from gamma.sim.scenes.types import SceneObject, episode_digest

RADIUS = 0.62  # B1Z1's footprint


@pytest.mark.parametrize("kind", OBJECT_KINDS)
def test_object_library_sizes(kind):
    rng = np.random.default_rng(7)
    for _ in range(5):
        parts, mass = make_parts(kind, rng)
        obj = SceneObject("o", kind, parts, np.zeros(3), np.array([1.0, 0, 0, 0]), mass)
        ext = obj.mesh.extents
        assert OBJECT_MIN_SIZE - 1e-6 <= ext.max() <= OBJECT_MAX_SIZE + 1e-6
        np.testing.assert_allclose(obj.mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
        assert mass > 0
        # the footprint disk covers every vertex
        assert np.hypot(*obj.mesh.vertices[:, :2].T).max() <= obj.radius + 1e-9


def test_episode_is_deterministic_in_its_seed():
    a = generate_episode(11, "b1z1", RADIUS, True)
    b = generate_episode(11, "b1z1", RADIUS, True)
    c = generate_episode(12, "b1z1", RADIUS, True)
    assert episode_digest(a) == episode_digest(b) != episode_digest(c)
    with pytest.raises(ValueError, match="seed"):
        generate_episode(-1, "b1z1", RADIUS, True)


@pytest.mark.parametrize("cluttered", [False, True])
def test_episode_layout_rules(cluttered):
    cfg = SceneConfig()
    for seed in range(6):
        ep = generate_episode(seed, "b1z1", RADIUS, cluttered)
        assert cfg.n_receptacles[0] <= len(ep.receptacles) <= cfg.n_receptacles[1]
        for r in ep.receptacles:
            assert 0.4 <= r.height <= 1.1
        target = ep.target_object
        assert target.mesh.extents.min() <= cfg.target_max_min_extent + 1e-9
        d = np.hypot(*(ep.start[:2] - target.pos[:2]))
        assert 1.0 <= d <= 2.5
        for g in ep.all_static():  # the robot's footprint disk is clear of static geometry
            half = g.size[:2] if g.type == "box" else np.array([g.size[0]] * 2)
            assert point_rect_distance(ep.start[:2], g.pos[:2], g.yaw, half) > RADIUS
        others = [o for o in ep.objects if o is not target]
        dists = [np.hypot(*(o.pos[:2] - target.pos[:2])) for o in others]
        if cluttered:
            assert len(others) >= 5
            assert max(dists) <= cfg.clutter_radius + 1e-9
        else:
            assert len(others) <= cfg.n_sparse_distractors[1]
            assert all(x >= cfg.sparse_clearance for x in dists)
        # every object rests on a receptacle top
        heights = [r.height for r in ep.receptacles]
        for o in ep.objects:
            bottom = o.pos[2] + o.mesh.bounds[0, 2]
            assert min(abs(bottom - h) for h in heights) < 2e-3


def test_compiled_scene_has_no_interpenetration():
    """Independent check with MuJoCo's collision detection: objects neither overlap each
    other nor sink into receptacles, and the robot at its start touches nothing."""
    robot = get_robot("b1z1")
    for seed in range(3):
        ep = generate_episode(seed, "b1z1", robot.base_radius, True)
        model, ix = build_model(robot, ep)
        d = mujoco.MjData(model)
        d.qpos[ix.base_qpos] = ep.start
        d.qpos[ix.arm_qpos] = robot.arm_home
        mujoco.mj_kinematics(model, d)
        mujoco.mj_collision(model, d)
        depth = [-c.dist for c in d.contact[:d.ncon]
                 if not (ix.robot_geom[c.geom[0]] and ix.robot_geom[c.geom[1]])]
        assert max(depth, default=0.0) < 2e-3
        robot_contacts = [c for c in d.contact[:d.ncon]
                          if ix.robot_geom[c.geom[0]] != ix.robot_geom[c.geom[1]]]
        assert robot_contacts == []


def test_objects_stand_still_in_physics():
    """Objects are generated in stable resting poses: after settling under gravity almost all
    of them stay within 1 cm and 10 degrees of their generated pose."""
    from gamma.geometry.rotations import matrix_to_quat, quat_angle
    from gamma.sim.tasks.pick import PickConfig, PickSim

    sim = PickSim(get_robot("b1z1"), PickConfig(mode="physics", settle_s=0.5),
                  grasp_source=lambda obj: None)
    moved = []
    for seed in range(4):
        ep = generate_episode(seed, "b1z1", RADIUS, True)
        sim.reset(ep)
        for j, o in enumerate(ep.objects):
            b = sim.index.object_body[j]
            ang = quat_angle(o.quat, matrix_to_quat(sim.data.xmat[b].reshape(3, 3)))
            moved.append(np.linalg.norm(sim.data.xpos[b] - o.pos) > 0.01 or ang > 0.17)
    assert np.mean(moved) < 0.1


def test_scenes_draw_objects_from_the_fixed_pool():
    from gamma.sim.scenes.objects import library_object

    cfg = SceneConfig()
    a, b = library_object("mug", 3), library_object("mug", 3)
    assert a is b  # cached
    ep = generate_episode(21, "b1z1", RADIUS, True)
    for o in ep.objects:
        assert 0 <= o.instance < cfg.object_pool
        parts, mass = library_object(o.kind, o.instance)
        assert o.parts is parts and o.mass == mass
    with pytest.raises(ValueError, match="kind"):
        library_object("teapot", 0)
    fresh = generate_episode(21, "b1z1", RADIUS, True, SceneConfig(object_pool=0))
    assert all(o.instance == -1 for o in fresh.objects)
