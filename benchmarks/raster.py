"""Depth-image rasterisation time per camera, against another git revision's rasteriser.

    python benchmarks/raster.py [--against REV] [--rounds 15]

renders the three cameras of PickSim (head and gripper 64x64, the gripper's 448x448
perception image) in their start poses on v1 episodes of both robots, and prints the median
time per image of this tree's ``gamma.geometry.raster``. With ``--against REV`` (e.g. a commit
before a change to the rasteriser) that revision's ``gamma/geometry/raster.py`` is loaded beside
it and timed in the same rounds, interleaved, and every image of both is compared bit for
bit (the run fails on any difference).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from hardware import describe, uptime

CASES = [("fetch", "noncluttered", 3), ("fetch", "cluttered", 3), ("fetch", "noncluttered", 10),
         ("b1z1", "noncluttered", 5), ("b1z1", "cluttered", 5)]
CAMERAS = ("head", "gripper", "perception")


def _load_revision(rev: str, folder: str):
    """The module ``gamma/geometry/raster.py`` as of git revision ``rev``."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src = subprocess.run(["git", "-C", root, "show", f"{rev}:gamma/geometry/raster.py"],
                         capture_output=True, text=True, check=True).stdout
    path = os.path.join(folder, "raster_baseline.py")
    with open(path, "w") as fh:
        fh.write(src.replace("cache=True", "cache=False"))  # no numba cache for a temp file
    spec = importlib.util.spec_from_file_location("raster_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _calls():
    """(camera name, rasterize arguments) of every camera of every case."""
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    calls = []
    for robot, kind, i in CASES:
        sim = PickSim(get_robot(robot))
        sim.reset(eval_episode(robot, kind, i))
        scene, d = sim.head._cam.scene, sim.data
        for name, cam in zip(CAMERAS, (sim.head, sim.gripper, sim._perception), strict=True):
            calls.append((name, (scene.world.copy(), scene.faces, scene.geom_face_start,
                                 scene.geom_radius, d.geom_xpos.copy(), cam._cam.geom_mask,
                                 cam.pose(d), cam.K, cam.config.width, cam.config.height,
                                 cam.config.max_depth)))
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default=None, help="git revision of the baseline")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()

    import gamma.geometry.raster as current

    print(describe("numpy", "numba", "mujoco"))
    print(f"before: {uptime()}")
    calls = _calls()
    with tempfile.TemporaryDirectory() as tmp:
        mods = {"this tree": current}
        if args.against:
            mods[args.against] = _load_revision(args.against, tmp)
        differ = 0
        for _, a in calls:  # compile, and compare the images
            out = [tuple(x.copy() for x in m.rasterize(*a)) for m in mods.values()]
            differ += any(not (np.array_equal(out[0][0], o[0]) and np.array_equal(out[0][1], o[1]))
                          for o in out[1:])
        times: dict = {}
        for _ in range(args.rounds):
            for tag, m in mods.items():
                for name, a in calls:
                    reps = 2 if name == "perception" else 20
                    t0 = time.perf_counter()
                    for _ in range(reps):
                        m.rasterize(*a)
                    times.setdefault((tag, name), []).append((time.perf_counter() - t0) / reps)
    print(f"after: {uptime()}")
    print(f"{len(calls)} images ({len(CASES)} episodes x {len(CAMERAS)} cameras), median of "
          f"{args.rounds} rounds, ms per image (mean over the episodes):")
    for name in CAMERAS:
        row = {tag: 1e3 * np.mean(np.median(np.reshape(times[(tag, name)], (args.rounds, -1)),
                                            axis=0)) for tag in mods}
        text = "  ".join(f"{tag}: {ms:.3f}" for tag, ms in row.items())
        if args.against:
            text += f"  (x{row[args.against] / row['this tree']:.2f})"
        print(f"  {name:10s} {text}")
    if args.against:
        print(f"images differing from {args.against}'s: {differ} of {len(calls)}")
        if differ:
            sys.exit(1)


if __name__ == "__main__":
    main()
