"""``gamma render-episode``: run one episode and write an image strip (.png) or video (.gif).

Each frame is the third-person view beside the head and gripper depth images
(gamma.sim.render). The episode is one of the fixed evaluation sets; the policy is the
privileged scripted planner (``--policy scripted``, gamma.baselines.scripted: it reads the
simulator's whole state) or uniform random actions with the grasp switch held off
(``--policy random``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from gamma.outputs import file_problem


@dataclass
class RenderEpisodeArgs:
    """Options of ``gamma render-episode``."""

    robot: Literal["fetch", "b1z1"] = "fetch"
    """Robot."""
    kind: Literal["noncluttered", "cluttered"] = "noncluttered"
    """Evaluation set."""
    index: int = 0
    """Episode index in the set."""
    policy: Literal["scripted", "random"] = "scripted"
    """The privileged scripted planner, or uniform random actions."""
    grasps: Literal["annotation", "analytic"] = "annotation"
    """Grasp source of the scripted policy and GraspSR: the mesh annotation, or the analytic
    top-down / side stand-in."""
    mode: Literal["kinematic", "physics"] = "kinematic"
    """Simulator mode."""
    max_steps: int | None = None
    """Step limit (None: the robot's episode_steps)."""
    frames: int = 6
    """Frames in a .png strip (evenly spaced over the episode)."""
    out: Path = Path("episode.png")
    """A .png image strip or a .gif video."""


def check(args: RenderEpisodeArgs) -> str | None:
    """The first problem with a ``gamma render-episode`` command line (one line), None when
    it can run; creates nothing."""
    from gamma.sim.episodes import available_size

    size = available_size(args.robot, args.kind)
    if not 0 <= args.index < size:
        return f"--index: expected 0 <= index < {size} ({args.robot}/{args.kind}), got {args.index}"
    if args.max_steps is not None and args.max_steps < 1:
        return f"--max-steps: expected >= 1, got {args.max_steps}"
    if args.frames < 1:
        return f"--frames: expected >= 1, got {args.frames}"
    return file_problem(args.out, (".png", ".gif"))


def run(args: RenderEpisodeArgs) -> int:
    from PIL import Image

    from gamma.baselines.scripted import ScriptedPolicy
    from gamma.sim.episodes import eval_episode
    from gamma.sim.render import episode_frame
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.grasps import analytic_grasps, mesh_annotation_source
    from gamma.sim.tasks.pick import PickConfig, PickSim

    problem = check(args)
    if problem is not None:
        raise ValueError(problem)
    source = analytic_grasps if args.grasps == "analytic" else mesh_annotation_source
    sim = PickSim(get_robot(args.robot), PickConfig(mode=args.mode, max_steps=args.max_steps),
                  source)
    obs, _ = sim.reset(eval_episode(args.robot, args.kind, args.index))
    policy = ScriptedPolicy(sim) if args.policy == "scripted" else None
    rng = np.random.default_rng(args.index)
    frames = [episode_frame(sim, obs)]
    while True:
        if policy is not None:
            action = policy.act()
        else:
            action = rng.uniform(-1, 1, sim.action_dim)
            action[-1] = -1.0
        obs, _, term, trunc, info = sim.step(action)
        frames.append(episode_frame(sim, obs))
        if term or trunc:
            break
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(args.out, save_all=True, append_images=images[1:], duration=100, loop=0)
    else:
        pick = np.unique(np.linspace(0, len(frames) - 1, max(1, args.frames)).astype(int))
        Image.fromarray(np.concatenate([frames[i] for i in pick], axis=0)).save(args.out)
    flags = {k: info.get(k) for k in ("gaze_success", "grasp_success", "lift_success")
             if k in info}
    print(f"{args.robot} {args.kind}[{args.index}] {args.policy}: {info['steps']} steps, "
          f"{info['collisions']} collisions, path {info['path_length']:.2f} m, {flags} "
          f"-> {args.out}")
    return 0
