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
    cfg = RewardConfig(t_max=100, success_on="distance")
    terms = observe_to_grasp_reward(
        graspability=[3.0, 1.0], graspability_prev=[1.0, 1.0], dgg=[0.05, 0.2],
        dgg_prev=[0.1, 0.1], step=[0, 100], ee_to_goal=[0.5, 0.1],
        grasp_called=[False, True], contact_force=[0.0, 30.0], config=cfg)
    s0 = 1 / (1 + math.exp(0.5))
    s1 = 1 / (1 + math.exp(-0.5))
    o2g = [(1 - s0) * 2.0 + s0 * 0.05, (1 - s1) * 0.0 + s1 * -0.1]
    np.testing.assert_allclose(terms.r_o2g, o2g)
    np.testing.assert_allclose(terms.total, [o2g[0] - 0.01, o2g[1] + 10.0 - 0.01 - 1e-3])
    assert set(terms.as_dict()) == {"r_go", "r_gg", "sigma", "r_o2g", "success", "slack",
                                    "force", "total"}
    with pytest.raises(ValueError, match="shape"):
        observe_to_grasp_reward(graspability=[1.0], graspability_prev=[1.0], dgg=[0.1, 0.1],
                                dgg_prev=[0.1, 0.1], step=[0, 0], ee_to_goal=[1, 1],
                                grasp_called=[0, 0], contact_force=[0, 0],
                                grasp_success=[0, 0])


def test_paper_preset():
    assert RewardConfig.paper().graspability == "score_sum"
    assert RewardConfig().graspability == "mean_score_sum"
    cfg = RewardConfig()
    assert (cfg.success_reward, cfg.success_distance, cfg.slack_penalty, cfg.force_penalty) == (
        10.0, 0.15, 1e-2, 1e-4)
    with pytest.raises(ValueError, match="slack_penalty"):
        RewardConfig(slack_penalty=-1.0)
