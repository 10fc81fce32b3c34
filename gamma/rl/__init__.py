"""Policy learning: the observation/action contract, the learning environment, PPO with a
DAgger warm start, checkpoints. Importing it registers the learning environment's Gymnasium
ids (gamma.rl.registration)."""

from gamma.rl.registration import register_envs

register_envs()
