"""Reward terms as pure functions of batched arrays (Sec. V-B)."""

from gamma.rewards.observe_to_grasp import (
    RewardConfig,
    RewardTerms,
    force_penalty,
    goal_distance_reward,
    grasp_observation_reward,
    gripper_to_grasp_reward,
    observe_to_grasp_reward,
    schedule_sigma,
    slack_penalty,
    success_reward,
    task_reward,
)

__all__ = ["RewardConfig", "RewardTerms", "force_penalty", "goal_distance_reward",
           "grasp_observation_reward", "gripper_to_grasp_reward", "observe_to_grasp_reward",
           "schedule_sigma", "slack_penalty", "success_reward", "task_reward"]
