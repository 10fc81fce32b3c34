"""``gamma render-episode``: run one evaluation episode of any method and write it as a video
(.mp4, .gif) or an image strip (.png).

The episode runs as in ``gamma eval`` (gamma.eval.runner.EpisodeRun: the same simulator,
pipeline, detector and policy, a learned method with its shipped checkpoint or
``--checkpoint``). Each frame shows, left to right: the robot and the target from behind, a
close view of the target from the side, both with the pipeline's valid grasps (the fused map,
or the latest detector call for methods without fusion) drawn as gripper outlines coloured by
score, then the head and the gripper depth images; above them a caption with the step, the
number of valid grasps and, at the end, the episode's GazeSR / GraspSR (/ LiftSR) flags.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from gamma.eval.methods import METHODS
from gamma.outputs import file_problem

#: Height of the caption above each frame, pixels (frame sizes stay multiples of 16, as the
#: MP4 encoder wants).
CAPTION = 32
SUFFIXES = (".mp4", ".gif", ".png")


@dataclass
class RenderEpisodeArgs:
    """Options of ``gamma render-episode``."""

    method: Literal[tuple(METHODS)] = "scripted"
    """The method acting (gamma.eval.methods: the privileged scripted planner, the servo
    controller, the sense-plan-act baselines, the learned policies)."""
    robot: Literal["fetch", "b1z1"] = "fetch"
    """Robot."""
    kind: Literal["noncluttered", "cluttered"] = "noncluttered"
    """Evaluation set."""
    set_version: Literal["v1", "v2"] = "v2"
    """Version of the evaluation sets (as gamma eval --set-version)."""
    index: int | None = None
    """Episode index in the set (None: 200, the first episode not tuned on, or the set's
    last where it holds no more)."""
    detector: Literal["oracle", "standin", "antipodal", "antipodal-prior", "cgn"] = "oracle"
    """Grasp detector of the pipeline (as gamma eval --detector)."""
    mode: Literal["kinematic", "physics"] = "kinematic"
    """Simulator mode; "physics" also tests the lift."""
    checkpoint: Path | None = None
    """A learned method's policy.pt (None: the one shipped for the method and robot)."""
    seed: int = 0
    """Seed of the detector noise (as gamma eval --seed)."""
    max_steps: int | None = None
    """Stop the video after this many steps (None: when the episode ends)."""
    frames: int = 6
    """Frames in a .png strip (evenly spaced over the episode)."""
    fps: int = 10
    """Frames per second of a video (one frame per step)."""
    out: Path = Path("episode.mp4")
    """An .mp4 or .gif video, or a .png image strip."""


def episode_index(args: RenderEpisodeArgs) -> int:
    """``--index``, or without it 200 (the first episode not tuned on), or the set's last
    where it holds no more."""
    if args.index is not None:
        return args.index
    from gamma.sim.episodes import available_size

    return min(200, available_size(args.robot, args.kind, args.set_version) - 1)


def check(args: RenderEpisodeArgs) -> str | None:
    """The first problem with a ``gamma render-episode`` command line (one line), None when
    it can run; creates nothing."""
    from gamma.sim.episodes import available_size

    size = available_size(args.robot, args.kind, args.set_version)
    index = episode_index(args)
    if not 0 <= index < size:
        return (f"--index: expected 0 <= index < {size} ({args.robot}/{args.kind}@"
                f"{args.set_version}), got {index}")
    for name in ("max_steps", "frames", "fps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            return f"--{name.replace('_', '-')}: expected >= 1, got {value}"
    problem = file_problem(args.out, SUFFIXES)
    if problem is not None:
        return problem
    if args.out.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        return ("--out: an .mp4 needs imageio with its ffmpeg plugin (pip install "
                "'gamma-mm[video]'); a .gif needs nothing more")
    if args.detector == "cgn":
        from gamma.perception.cgn import INSTALL_COMMAND, cgn_available

        if not cgn_available():
            return f"--detector cgn needs the optional package cgn-pytorch: `{INSTALL_COMMAND}`"
    from gamma.rl.methods import METHODS as LEARNED

    if args.checkpoint is not None and args.method not in LEARNED:
        return f"--checkpoint: {args.method} is not a learned method ({', '.join(LEARNED)})"
    if args.method in LEARNED:
        from gamma.rl.agent import default_checkpoint, read_policy_file

        try:
            path = args.checkpoint or default_checkpoint(args.method, args.robot)
            trained = read_policy_file(path)["config"].get("train", {}).get("robot")
        except (FileNotFoundError, ValueError) as err:
            return str(err)
        if trained != args.robot:
            return f"--checkpoint: {path} is a policy of {trained}, not of {args.robot}"
    return None


def frame(run, output, caption: str) -> np.ndarray:
    """(CAPTION + PANEL, 4 * PANEL, 3) uint8: under a caption, the robot and the target from
    behind, a close view of the target from the side (both with the pipeline's valid grasps
    drawn), the head depth and the gripper depth (each scaled to its own nearest 99%)
    (gamma.sim.render).

    Args:
        run: the episode (gamma.eval.runner.EpisodeRun).
        output: the PipelineOutput of the latest step (None before the first).
        caption: the text above the frame.
    """
    from PIL import Image, ImageDraw

    from gamma.plotting import draw_grasps_on_image
    from gamma.sim.render import (
        close_up_camera,
        colorize_depth,
        third_person,
        third_person_camera,
    )

    grasps = run.pipeline.maps.grasps(0) if output is not None else None
    panels = []
    for camera in (third_person_camera(run.sim), close_up_camera(run.sim)):
        view = third_person(run.sim, camera=camera)
        if grasps is not None:
            view = draw_grasps_on_image(view, grasps, *camera, vmin=0.0)
        panels.append(view)
    for name in ("head_depth", "gripper_depth"):
        depth = np.asarray(run.obs[name], float)
        seen = depth[np.isfinite(depth) & (depth > 0)]
        panels.append(colorize_depth(depth, far=float(np.percentile(seen, 99)) if len(seen)
                                     else 1.0))
    panels = np.concatenate(panels, axis=1)
    top = Image.new("RGB", (panels.shape[1], CAPTION), (255, 255, 255))
    ImageDraw.Draw(top).text((6, 9), caption, fill=(0, 0, 0))
    return np.concatenate([np.asarray(top), panels], axis=0)


def _flags(info: dict) -> str:
    names = (("gaze_success", "GazeSR"), ("grasp_success", "GraspSR"),
             ("lift_success", "LiftSR"))
    return ", ".join(f"{label} {'yes' if info[k] else 'no'}" for k, label in names
                     if info.get(k) is not None)


def write(frames: list[np.ndarray], out: Path, fps: int, strip: int) -> None:
    """Write the frames as an .mp4 (imageio's ffmpeg plugin, H.264) or .gif video, or as a
    .png strip of ``strip`` frames evenly spaced (the first and the last among them)."""
    from PIL import Image

    out.parent.mkdir(parents=True, exist_ok=True)
    suffix = out.suffix.lower()
    if suffix == ".mp4":
        import imageio.v2 as imageio

        imageio.mimwrite(out, frames, fps=fps, codec="libx264", quality=7,
                         macro_block_size=16)
    elif suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    else:
        pick = np.unique(np.linspace(0, len(frames) - 1, strip).astype(int))
        Image.fromarray(np.concatenate([frames[i] for i in pick], axis=0)).save(out)


def run(args: RenderEpisodeArgs) -> int:
    from gamma.eval.runner import EpisodeRun, EvalConfig

    index = episode_index(args)  # the command line passed check (gamma.cli runs it first)
    config = EvalConfig(method=args.method, robot=args.robot, kind=args.kind, start=index,
                        n_episodes=1, detector=args.detector, mode=args.mode, seed=args.seed,
                        set_version=args.set_version,
                        checkpoint=None if args.checkpoint is None else str(args.checkpoint))
    run = EpisodeRun(config, index)
    name = f"{args.method} {args.robot}/{args.kind}@{args.set_version}[{index}]"
    frames = [frame(run, None, f"{name}  step 0")]
    steps = 0
    while not run.done and (args.max_steps is None or steps < args.max_steps):
        _, output = run.step()
        steps += 1
        caption = f"{name}  step {steps}: {int(output.n_valid[0])} valid grasps"
        if run.done:
            caption += "  -  " + (_flags(run.info) or "ended")
        frames.append(frame(run, output, caption))
    write(frames, args.out, args.fps, args.frames)
    info = run.info or {}
    ended = "ended" if run.done else f"stopped at --max-steps {args.max_steps}"
    print(f"{name}: {steps} steps ({ended}), {info.get('collisions', 0)} collisions"
          f"{', ' + _flags(info) if run.done else ''} -> {args.out}")
    return 0
