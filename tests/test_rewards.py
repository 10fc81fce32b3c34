"""Reward terms of Sec. V-B against hand-computed values."""

import math

import numpy as np
import pytest

from gamma.rewards import (
    RewardConfig,
    force_penalty,
    gripper_to_grasp_reward,
    observe_to_grasp_reward,
    schedule_sigma,
    success_reward,
    task_reward,
)


def test_sigma_schedule():
    s = schedule_sigma([0, 150, 300, 600], t_max=300)
    expect = [1 / (1 + math.exp(0.5 - t / 300)) for t in (0, 150, 300, 600)]
    np.testing.assert_allclose(s, expect)
    assert s[1] == pytest.approx(0.5)  # t = t_max / 2
    assert np.all(np.diff(s) > 0)


def test_gripper_to_grasp_reward_handles_no_grasps():
    r = gripper_to_grasp_reward([0.2, np.inf, 0.1, np.inf], [0.3, 0.5, np.inf, np.inf])
    np.testing.assert_allclose(r, [0.1, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="dgg"):
        gripper_to_grasp_reward([np.nan], [0.1])


def test_success_and_force_terms():
    np.testing.assert_array_equal(
        success_reward([0.1, 0.1, 0.2], [True, False, True]), [10.0, 0.0, 0.0])
    np.testing.assert_allclose(force_penalty([0.0, 20.0, 120.0]), [0.0, 0.0, -0.01])
    np.testing.assert_allclose(force_penalty([1020.0], max_penalty=0.01), [-0.01])
    with pytest.raises(ValueError, match="contact_force"):
        force_penalty([-1.0])


def test_success_on_grasp_or_distance():
    # GraspSR (the default): a call 5 cm away that missed every grasp pays nothing, a call
    # 30 cm away that the flag says met GraspSR (it cannot, but the rule reads only the flag)
    # pays; the paper's distance rule pays the near call
    d, called, ok = [0.05, 0.3, 0.05], [True, True, False], [False, True, True]
    np.testing.assert_array_equal(success_reward(d, called, ok, on="grasp"), [0.0, 10.0, 0.0])
    np.testing.assert_array_equal(success_reward(d, called, ok, on="distance"), [10.0, 0, 0])
    with pytest.raises(ValueError, match="grasp_success"):
        success_reward(d, called, on="grasp")
    with pytest.raises(ValueError, match="on"):
        success_reward(d, called, ok, on="near")
    assert RewardConfig().success_on == "grasp"
    assert RewardConfig.paper().success_on == "distance"


def test_task_reward_is_success_plus_slack():
    r = task_reward(ee_to_goal=[0.05, 0.05, np.inf], grasp_called=[True, True, False],
                    grasp_success=[True, False, False])
    np.testing.assert_allclose(r, [10.0 - 0.01, -0.01, -0.01])
    r = task_reward(ee_to_goal=[0.05, 0.2], grasp_called=[True, True],
                    grasp_success=[False, True], config=RewardConfig.paper())
    np.testing.assert_allclose(r, [10.0 - 0.01, -0.01])


def test_total_by_hand():
    cfg = RewardConfig(t_max=100, success_on="distance", graspability_cap=None, gg_weight=1.0,
                       approach_weight=0.0)
    terms = observe_to_grasp_reward(
        graspability=[3.0, 1.0], graspability_prev=[1.0, 1.0], dgg=[0.05, 0.2],
        dgg_prev=[0.1, 0.1], step=[0, 100], ee_to_goal=[0.5, 0.1],
        grasp_called=[False, True], contact_force=[0.0, 30.0], config=cfg)
    s0 = 1 / (1 + math.exp(0.5))
    s1 = 1 / (1 + math.exp(-0.5))
    o2g = [(1 - s0) * 2.0 + s0 * 0.05, (1 - s1) * 0.0 + s1 * -0.1]
    np.testing.assert_allclose(terms.r_o2g, o2g)
    np.testing.assert_allclose(terms.total, [o2g[0] - 0.01, o2g[1] + 10.0 - 0.01 - 1e-3])
    assert set(terms.as_dict()) == {"r_go", "r_gg", "sigma", "r_o2g", "approach", "success",
                                    "slack", "force", "total"}
    with pytest.raises(ValueError, match="shape"):
        observe_to_grasp_reward(graspability=[1.0], graspability_prev=[1.0], dgg=[0.1, 0.1],
                                dgg_prev=[0.1, 0.1], step=[0, 0], ee_to_goal=[1, 1],
                                grasp_called=[0, 0], contact_force=[0, 0],
                                grasp_success=[0, 0], ee_to_goal_prev=[1, 1])


def test_graspability_cap_and_gg_weight():
    # cap 10: G 4 -> 12 enters as 0.4 -> 1.0; r_gg is scaled by gg_weight; at t = 0
    # sigma = 1 / (1 + e^0.5)
    cfg = RewardConfig(t_max=100, graspability_cap=10.0, gg_weight=5.0)
    kw = dict(dgg=[0.1], dgg_prev=[0.3], step=[0], ee_to_goal=[1.0], grasp_called=[False],
              contact_force=[0.0], grasp_success=[False], ee_to_goal_prev=[1.2], config=cfg)
    t = observe_to_grasp_reward(graspability=[12.0], graspability_prev=[4.0], **kw)
    s0 = 1 / (1 + math.exp(0.5))
    np.testing.assert_allclose([t.r_go[0], t.r_gg[0]], [0.6, 1.0])
    np.testing.assert_allclose(t.r_o2g, (1 - s0) * 0.6 + s0 * 1.0)
    # a whole episode's r_go telescopes to at most 1 however large G grows
    g = np.array([0.0, 3.0, 9.0, 30.0, 80.0])
    total = sum(observe_to_grasp_reward(graspability=[g[i + 1]], graspability_prev=[g[i]],
                                        **kw).r_go[0] for i in range(4))
    assert total == pytest.approx(1.0)
    with pytest.raises(ValueError, match="graspability_cap"):
        RewardConfig(graspability_cap=0.0)


@pytest.mark.parametrize(("gate", "expected"), [("no_grasps", [0.4, 0.0, 0.0]),
                                               ("always", [0.4, 0.4, 0.0])])
def test_approach_term_and_its_gate(gate, expected):
    cfg = RewardConfig(approach_weight=2.0, approach_gate=gate)
    t = observe_to_grasp_reward(
        graspability=[0.0, 5.0, 0.0], graspability_prev=[0.0, 5.0, 0.0],
        dgg=[np.inf, 0.2, np.inf], dgg_prev=[np.inf, 0.3, np.inf], step=[5, 5, 5],
        ee_to_goal=[0.8, 0.8, 0.8], ee_to_goal_prev=[1.0, 1.0, 1.0],
        grasp_called=[False, False, True], contact_force=[0, 0, 0],
        grasp_success=[False, False, False], config=cfg)
    # 0.2 m closer with nothing fused pays 0.4; with fused grasps only ungated; a call (no
    # motion) pays no approach
    np.testing.assert_allclose(t.approach, expected)
    with pytest.raises(ValueError, match="approach_gate"):
        RewardConfig(approach_gate="sometimes")
    with pytest.raises(ValueError, match="ee_to_goal_prev"):
        observe_to_grasp_reward(graspability=[0.0], graspability_prev=[0.0], dgg=[np.inf],
                                dgg_prev=[np.inf], step=[0], ee_to_goal=[1.0],
                                grasp_called=[False], contact_force=[0.0],
                                grasp_success=[False], config=cfg)


def test_goal_distance_reward():
    from gamma.rewards import goal_distance_reward

    np.testing.assert_allclose(goal_distance_reward([0.5, 1.0], [0.7, 0.9], weight=2.0),
                               [0.4, -0.2])
    with pytest.raises(ValueError, match="finite"):
        goal_distance_reward([np.inf], [1.0])


def test_paper_preset():
    assert RewardConfig.paper().graspability == "score_sum"
    assert (RewardConfig.paper().graspability_cap, RewardConfig.paper().gg_weight) == (None, 1.0)
    assert RewardConfig().graspability == "mean_score_sum"
    cfg = RewardConfig()
    assert (cfg.success_reward, cfg.success_distance, cfg.slack_penalty, cfg.force_penalty) == (
        10.0, 0.15, 1e-2, 1e-4)
    with pytest.raises(ValueError, match="slack_penalty"):
        RewardConfig(slack_penalty=-1.0)
