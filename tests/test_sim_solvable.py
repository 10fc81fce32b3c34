"""The solvability test that keeps an episode in a v1 set (gamma.sim.tasks.solvable)."""

import numpy as np
import pytest

from gamma.geometry.rotations import matrix_to_quat
from gamma.grasps import GraspSet
from gamma.sim.robots import get_robot
from gamma.sim.scenes.types import Episode, ObjectPart, SceneObject, StaticGeom
from gamma.sim.tasks.pick import PickSim
from gamma.sim.tasks.solvable import check_solvable

#: A flat package (6 x 10 x 2 cm) on a 70 cm table, Fetch 1.2 m away facing it.
TABLE = StaticGeom("box", np.array([2.5, 1.0, 0.35]), np.array([0.3, 0.3, 0.35]))
PACKAGE = ObjectPart("box", np.array([0.03, 0.05, 0.01]), np.zeros(3),
                     np.array([1.0, 0, 0, 0]))


def _episode() -> Episode:
    target = SceneObject("obj0", "package", (PACKAGE,), np.array([2.5, 1.0, 0.711]),
                         np.array([1.0, 0, 0, 0]), 0.1)
    return Episode(0, "fetch", False, np.array([6.0, 6.0]), (TABLE,), (), (target,), 0,
                   np.array([1.3, 1.0, 0.0]))


def _source(approach, closing, height=0.0):
    """Object-frame grasps ``height`` m above the package's centre with the given approach
    and closing axes (rotation columns approach, closing, height)."""
    a, c = np.asarray(approach, float), np.asarray(closing, float)
    R = np.stack([a, c, np.cross(a, c)], axis=1)

    def source(obj):
        q = np.tile(matrix_to_quat(R), (3, 1))
        p = np.tile([0.0, 0.0, height], (3, 1))
        return GraspSet(q, p, [0.9, 0.8, 0.7], widths=[0.06, 0.06, 0.06])

    return source


@pytest.mark.parametrize("approach, closing, height, solvable, reason", [
    # fingers above and below the flat package: the lower one passes through the table
    ([1, 0, 0], [0, 0, 1], 0.0, False, "no-support-clear-grasp"),
    ([0, 1, 0], [0, 0, 1], 0.0, False, "no-support-clear-grasp"),
    # from above across its 6 cm, at its centre: the finger tips (2 cm past the grasp point)
    # would go 1 cm into the table
    ([0, 0, -1], [1, 0, 0], 0.0, False, "no-support-clear-grasp"),
    # the same 1.5 cm higher: the tips stay above the table, and Fetch reaches it
    ([0, 0, -1], [1, 0, 0], 0.015, True, "solvable"),
])
def test_generation_keeps_only_reachable_support_clear_grasps(approach, closing, height,
                                                               solvable, reason):
    sim = PickSim(get_robot("fetch"), grasp_source=_source(approach, closing, height))
    sim.reset(_episode())
    result = check_solvable(sim)
    assert result.n_annotated == 3
    assert result.solvable is solvable and result.reason == reason
    if solvable:  # the grasp it found is one of the annotated ones, reachable from a base pose
        assert result.base is not None and result.n_clear == 3
        np.testing.assert_allclose(result.grasp[:3, 3], [2.5, 1.0, 0.711 + height], atol=1e-9)
    else:
        assert result.n_clear == 0 and result.base is None


def test_a_target_out_of_the_arms_reach_is_unreachable():
    high = StaticGeom("box", np.array([2.5, 1.0, 1.0]), np.array([0.3, 0.3, 1.0]))
    target = SceneObject("obj0", "package", (PACKAGE,), np.array([2.5, 1.0, 2.011]),
                         np.array([1.0, 0, 0, 0]), 0.1)
    episode = Episode(0, "fetch", False, np.array([6.0, 6.0]), (high,), (), (target,), 0,
                      np.array([1.3, 1.0, 0.0]))
    sim = PickSim(get_robot("fetch"), grasp_source=_source([0, 0, -1], [1, 0, 0], 0.015))
    sim.reset(episode)
    result = check_solvable(sim)
    assert result.n_clear == 3 and not result.solvable and result.reason == "unreachable"
    assert result.tried >= 1
