"""Training data and training of the wall prior (``wall_prior``), on generated shapes only.

    python -m gamma.perception.detector.wall_prior_training            # the shipped weights
    python -m gamma.perception.detector.wall_prior_training --seeds 1000 1001 --epochs 5 \\
        --out /tmp/prior.pt                                            # a quick look

Data: single views of ``gamma.perception.shapes.random_shape`` (every family, ``per_family``
shapes per seed, drawn in ``shapes.FAMILIES`` order) on a table, rendered at ``width`` pixels
(429: the density of the simulator's perception image at the views' 0.45 m, as
``benchmarks/detector.py --perception``), from elevations of 30-70 degrees and any azimuth;
the detector runs with the prior admitting every candidate with an unseen wall that the
hand-made tests drop (probability 1, threshold 0), and each such candidate among its returned
grasps is labelled good or not by ``MeshTruth.check`` on the true mesh. The default seeds
(1000-1059) are disjoint from every seed of the detector benchmark (2024, 7, 99, 5, 11, 13,
17, 23, 31, 37, 41, 43). Deterministic for its arguments on one thread.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from pathlib import Path

import numpy as np
import torch

from gamma.geometry.camera import roi_mask
from gamma.perception import render, shapes
from gamma.perception.detector.antipodal import AntipodalDetector
from gamma.perception.detector.config import AntipodalConfig, WallPriorConfig
from gamma.perception.detector.wall_prior import SHIPPED_WEIGHTS, WallPriorNet
from gamma.perception.protocol import View
from gamma.perception.quality import MeshTruth

#: Seeds of the shipped weights' training views.
TRAIN_SEEDS = tuple(range(1000, 1060))
#: Points per patch of the shipped weights.
PATCH_POINTS = 384
#: Image width of the training views (height 3/4 of it, 45 degrees vertical field of view).
VIEW_WIDTH = 429


def _admit_all(patch: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
    return torch.ones(patch.shape[0], dtype=patch.dtype)


def _collect_seed(args) -> dict:
    """``collect``'s rows of one seed (views numbered from 0 within it; {} for none)."""
    seed, families, per_family, width, patch_points = args
    torch.set_num_threads(1)
    det = AntipodalDetector(AntipodalConfig(wall_prior=WallPriorConfig(
        learned=True, prior_threshold=0.0)), wall_prior=(_admit_all, patch_points))
    out = {"patch": [], "features": [], "good": [], "family": [], "view": []}
    rng = np.random.default_rng(seed)
    view = -1
    for fam in shapes.FAMILIES:
        for _ in range(per_family):
            # every family is drawn, so that a family's views do not depend on `families`
            mesh = shapes.random_shape(fam, rng)
            elevation, azimuth = rng.uniform(30, 70), rng.uniform(0, 360)
            view += 1
            if fam not in families:
                continue
            centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
            pose = render.orbit_poses(centre, 0.45, elevation, azimuth)[0]
            pts = render.render_points(mesh, pose, width=width, height=width * 3 // 4)
            inside = roi_mask(pts, centre, 0.10)
            grasps = det.detect_views([View(pts[inside], pose, pts[~inside])])
            on = ~np.isnan(det.last_info.prior)
            if not on.any():
                continue
            truth = MeshTruth(mesh).check(grasps[np.nonzero(on)[0]])
            patch, feats = det.last_info.prior_inputs
            out["patch"].append(patch.astype(np.float32))
            out["features"].append(feats.astype(np.float32))
            out["good"].append(truth.good)
            out["family"].append(np.full(len(patch), shapes.FAMILIES.index(fam)))
            out["view"].append(np.full(len(patch), view))
    if not out["good"]:
        return {}
    return {key: np.concatenate(v) for key, v in out.items()}


def collect(seeds, families=shapes.FAMILIES, per_family: int = 30, width: int = VIEW_WIDTH,
            patch_points: int = PATCH_POINTS, workers: int = 1,
            progress: bool = False) -> dict:
    """Labelled prior inputs from single views of generated shapes (see the module docstring);
    the same rows whatever ``workers`` (processes, one seed each at a time).

    Returns:
        dict of numpy arrays, one row per candidate, in seed order: ``patch`` (P, K, 7),
        ``features`` (P, 8), ``good`` (P,) bool, ``family`` (P,) index into
        ``shapes.FAMILIES``, ``view`` (P,) running index of the view over seeds and families.

    Raises:
        ValueError for an unknown family or no candidate at all.
    """
    unknown = set(families) - set(shapes.FAMILIES)
    if unknown:
        raise ValueError(f"families: unknown {sorted(unknown)}; expected some of "
                         f"{shapes.FAMILIES}")
    if workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    jobs = [(seed, tuple(families), per_family, width, patch_points) for seed in seeds]
    per_seed = per_family * len(shapes.FAMILIES)
    parts = []
    t0 = time.perf_counter()
    pool = multiprocessing.get_context("spawn").Pool(workers) if workers > 1 else None
    try:
        rows = pool.imap(_collect_seed, jobs) if pool else map(_collect_seed, jobs)
        for i, part in enumerate(rows):
            if part:
                part["view"] = part["view"] + i * per_seed
                parts.append(part)
            if progress:
                n = sum(len(p["good"]) for p in parts)
                print(f"seed {jobs[i][0]}: {(i + 1) * per_seed} views, {n} candidates, "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
    finally:
        if pool:
            pool.close()
    if not parts:
        raise ValueError("no candidate with an unseen wall in these views")
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def train(data: dict, epochs: int = 30, seed: int = 0, lr: float = 1e-3,
          batch: int = 128) -> WallPriorNet:
    """A ``WallPriorNet`` fitted to ``collect``'s data (binary cross-entropy, Adam, weight
    decay 1e-4), deterministic for ``seed`` on one thread."""
    if epochs < 1:
        raise ValueError(f"epochs: must be >= 1, got {epochs}")
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    net = WallPriorNet()
    opt = torch.optim.Adam(net.parameters(), lr, weight_decay=1e-4)
    patch, feats = torch.tensor(data["patch"]), torch.tensor(data["features"])
    good = torch.tensor(data["good"], dtype=torch.float32)
    net.train()
    for _ in range(epochs):
        perm = torch.randperm(len(good), generator=gen)
        for b in range(0, len(good), batch):
            i = perm[b:b + batch]
            loss = torch.nn.functional.binary_cross_entropy_with_logits(
                net(patch[i], feats[i]), good[i])
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()
    return net


def predict(net: WallPriorNet, data: dict) -> np.ndarray:
    """(P,) probabilities of a good grasp of ``collect``'s rows."""
    with torch.no_grad():
        return torch.sigmoid(net(torch.tensor(data["patch"]),
                                 torch.tensor(data["features"]))).cpu().numpy()


def save(net: WallPriorNet, path: str | Path, meta: dict) -> None:
    """Write ``net`` and ``meta`` (with ``patch_points``) for ``wall_prior.WallPrior``."""
    if "patch_points" not in meta:
        raise ValueError("meta: needs 'patch_points'")
    torch.save({"state_dict": net.state_dict(), "meta": dict(meta)}, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(TRAIN_SEEDS))
    parser.add_argument("--per-family", type=int, default=30)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--workers", type=int, default=1,
                        help="processes collecting the views (the same data for any number)")
    parser.add_argument("--out", type=Path, default=SHIPPED_WEIGHTS)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    data = collect(args.seeds, per_family=args.per_family, workers=args.workers,
                   progress=True)
    print(f"{len(data['good'])} candidates, {data['good'].mean():.3f} good; per family: " +
          ", ".join(f"{f} {int((data['family'] == i).sum())}"
                    for i, f in enumerate(shapes.FAMILIES)))
    net = train(data, args.epochs)
    p = predict(net, data)
    print(f"trained in {time.perf_counter() - t0:.0f} s; training rows with p >= 0.5: "
          f"{(p >= 0.5).mean():.3f}, of them good {data['good'][p >= 0.5].mean():.3f}")
    save(net, args.out, {"patch_points": PATCH_POINTS, "seeds": list(args.seeds),
                         "per_family": args.per_family, "epochs": args.epochs,
                         "view_width": VIEW_WIDTH})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
