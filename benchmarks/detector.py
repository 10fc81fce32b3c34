"""Quality and speed of the built-in antipodal detector, coverage of the mesh annotation, and
the noise of the oracle measured against the detector on the same views.

    python benchmarks/detector.py             # full run (~5 minutes on 2 cores)
    python benchmarks/detector.py --quick     # 2 shapes per family, fewer repeats
    python benchmarks/detector.py --skip annotation oracle speed full --perception --shapes 30 \
        --seed 17 23                           # single views at the perception image's density
    python benchmarks/detector.py --skip annotation oracle speed full baseline --perception \
        --shapes 30 --seed 17 23 --arc 7       # also 7 views of each shape together
    python benchmarks/detector.py --skip annotation oracle speed full baseline --perception \
        --shapes 30 --seed 17 23 --prior        # beside the detector with its learned wall prior
    python benchmarks/detector.py --skip annotation oracle speed full baseline --perception \
        --shapes 10 --cgn                      # beside cgn-pytorch's Contact-GraspNet (optional)
    python benchmarks/detector.py --skip annotation oracle speed --shapes 30 --seed 7
    python benchmarks/detector.py --skip annotation oracle speed --shapes 30 \
        --seed 17 23 31 37 41 43       # 180 shapes per family, pooled, with intervals
    python benchmarks/detector.py --skip annotation oracle speed full baseline --shapes 30 \
        --seed 2024 7 99 5 11 13 17 23 31 37 41 43    # single views of 360 shapes per family

Figures:
- quality: fraction of the top-20 grasps that are antipodal (mu = 0.4, opening within the
  gripper) and collision-free with the true mesh and table, on single-view and full clouds per
  shape family (targets >= 80 % and >= 90 %), and the share of views that give at least one
  such grasp (recall of views); with ``--arc N`` also on N views of each shape together
  (the single view and the N - 1 before it along an arc); baseline in the same run: the same
  detector without its occlusion check and with GraspNet's full friction range (mu <= 1);
- speed: a 2,000-point RoI on one core (torch.set_num_threads(1)), median ms (target
  <= 50 ms), grasps/s, the stage that dominates; baselines: float64, and a naive loop that
  scores one candidate per call;
- annotation: grasps per shape and their coverage of an independent denser annotation
  (another seed, twice the seeds);
- oracle noise: the built-in detector's top grasps matched to the annotation: position and
  rotation error, outliers, recall (1 - dropout), duplicates.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np
import torch
from hardware import describe

from gamma.geometry.camera import roi_mask
from gamma.grasps.symmetry import grasp_rotation_angle
from gamma.perception import render, shapes
from gamma.perception.annotation import AnnotationConfig, annotate
from gamma.perception.detector import (
    FULL_CLOUD,
    WITH_WALL_PRIOR,
    AntipodalConfig,
    AntipodalDetector,
    ComputeConfig,
    ScoringConfig,
    VisibilityConfig,
)
from gamma.perception.oracle import OracleConfig, OracleDetector
from gamma.perception.protocol import View, detect_views
from gamma.perception.quality import MeshTruth

TOP = 20


#: Single-view image width, pixels (height 3/4 of it; 45 degree vertical field of view, 0.45 m
#: away: 240 gives ~2.1 mm between neighbouring points on the object); ``--width``.
WIDTH = 240
#: Views of the arc (``--arc``; 0: none): the single view and the views before it, every
#: ``ARC_STEP_DEG`` in azimuth at its elevation and distance.
ARC_VIEWS = 0
#: Azimuth between the arc's views, degrees: the sense-plan-act sweep turns 60 degrees in 60
#: steps and the pipeline detects every 10.
ARC_STEP_DEG = 10.0
#: Vertical field of view of the single views (gamma.perception.render's default), degrees.
VIEW_FOVY_DEG = 45.0


def perception_width() -> int:
    """Single-view width giving the points of a view 0.45 m away the spacing of the
    simulator's perception image (PickConfig.perception_size over the gripper cameras' 60
    degrees) at that distance."""
    from gamma.geometry.camera import point_spacing
    from gamma.sim.tasks.pick import PickConfig

    target = point_spacing(0.45, PickConfig().perception_size[1], 60.0)
    height = 0.45 * 2 * np.tan(np.radians(VIEW_FOVY_DEG) / 2) / target
    return round(float(height) * 4 / 3)


class FullOpening:
    """A detector's grasps checked at the gripper's full opening: Contact-GraspNet's widths
    are predicted contact distances (half of them 0), not openings, so a real execution opens
    fully and closes."""

    def __init__(self, detector):
        self.detector = detector

    def detect(self, points, camera_pose, *, scene_points=None):
        from gamma.grasps import GraspSet

        g = self.detector.detect(points, camera_pose, scene_points=scene_points)
        return GraspSet(g.quaternions, g.positions, g.scores, depths=g.depths)


def scene(mesh, rng):
    """One random single view, an 8-view full cloud of a shape on a table (world frame) and,
    with ``ARC_VIEWS``, the views of an arc ending at the single view (``View`` list, oldest
    first; empty without)."""
    centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
    elevation, azimuth = rng.uniform(30, 70), rng.uniform(0, 360)
    pose = render.orbit_poses(centre, 0.45, elevation, azimuth)[0]
    single = render.render_points(mesh, pose, width=WIDTH, height=WIDTH * 3 // 4,
                                  fovy_deg=VIEW_FOVY_DEG)
    ring = render.orbit_poses(centre, 0.45, [25, 60], np.arange(0, 360, 90) + rng.uniform(0, 90))
    full = np.concatenate([render.render_points(mesh, p, width=160, height=120) for p in ring])
    arc = []
    for step in range(ARC_VIEWS - 1, 0, -1):
        p = render.orbit_poses(centre, 0.45, elevation, azimuth - step * ARC_STEP_DEG)[0]
        arc.append(roi_view(render.render_points(mesh, p, width=WIDTH, height=WIDTH * 3 // 4,
                                                 fovy_deg=VIEW_FOVY_DEG), centre, p))
    if ARC_VIEWS:
        arc.append(roi_view(single, centre, pose))
    return centre, pose, single, full, arc


def split(points, centre):
    inside = roi_mask(points, centre, 0.10)
    return points[inside], points[~inside]


def roi_view(points, centre, pose) -> View:
    """A cloud as a ``View``: its RoI around ``centre``, the rest as scene points."""
    roi, rest = split(points, centre)
    return View(roi, pose, rest)


def quality(cases, detectors) -> dict:
    """{(detector name, cloud kind, family): (V, 6) per view (good, antipodal, free,
    returned, and of them kept by the wall prior: good, returned)}."""
    out = {}
    for fam, mesh, centre, pose, single, full, arc in cases:
        truth = MeshTruth(mesh)
        # one view is a detector's own detect (detect_views passes it on as it is)
        for kind, views in (("single", [roi_view(single, centre, pose)]),
                            ("full", [roi_view(full, centre, pose)]), ("arc", arc)):
            for name, det in detectors.get(kind, {}).items():
                g = detect_views(det, views)[:TOP]
                t = truth.check(g)
                info = getattr(det, "last_info", None)
                prior = np.zeros(len(g), dtype=bool)
                if info is not None and len(getattr(info, "prior", [])) >= len(g):
                    prior = ~np.isnan(info.prior[:len(g)])
                out.setdefault((name, kind, fam), []).append(
                    [t.good.sum(), t.antipodal.sum(), t.collision_free.sum(), len(g),
                     t.good[prior].sum(), prior.sum()])
    return {k: np.array(v, dtype=np.float64) for k, v in out.items()}


def bootstrap_interval(views: np.ndarray, n_boot: int = 2000, seed: int = 0):
    """95 % interval of the pooled good share, resampling whole views: the grasps of one view
    share its errors, so a per-grasp interval would be too narrow. ``views``: (V, 6)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(views), size=(n_boot, len(views)))
    good, n = views[idx, 0].sum(1), views[idx, 3].sum(1)
    share = good[n > 0] / n[n > 0]
    return np.percentile(share, [2.5, 97.5]) if share.size else (np.nan, np.nan)


def print_quality(q, names):
    print(f"\n## Quality: top-{TOP} grasps antipodal (mu 0.4) and collision-free, true geometry")
    print(f"{'detector':<10} {'cloud':<7} {'family':<9} {'good':>6} {'antip.':>7} {'free':>6} "
          f"{'grasps/view':>12} {'views w/ grasps':>16} {'w/ a good one':>14} "
          f"{'95% CI (views)':>15}")
    for kind in ("single", "arc", "full"):
        for name in names:
            tot = np.zeros(6)
            per_family, n_views = [], 0
            for fam in shapes.FAMILIES:
                views = q.get((name, kind, fam))
                if views is None:
                    continue
                v = views.sum(0)
                tot += v
                n_views += len(views)
                found = (f"{int((views[:, 3] > 0).sum()):>7d} of {len(views):<6d} "
                         f"{(views[:, 0] > 0).mean():>13.0%}")  # recall of views
                if v[3] == 0:       # no grasp at all: no precision to report
                    print(f"{name:<10} {kind:<7} {fam:<9} {'-':>6} {'-':>7} {'-':>6} "
                          f"{0.0:12.1f} {found}")
                    continue
                n = v[3]
                per_family.append(v[0] / n)
                lo, hi = bootstrap_interval(views)
                print(f"{name:<10} {kind:<7} {fam:<9} {v[0] / n:6.1%} {v[1] / n:7.0%} "
                      f"{v[2] / n:6.0%} {v[3] / len(views):12.1f} {found} "
                      f" {lo:6.1%}-{hi:.1%}")
            if not per_family:
                continue
            n = max(tot[3], 1)
            target = 0.9 if kind == "full" else 0.8
            print(f"{name:<10} {kind:<7} {'ALL':<9} {tot[0] / n:6.1%} {tot[1] / n:7.0%} "
                  f"{tot[2] / n:6.0%} {tot[3] / max(n_views, 1):12.1f}   target >= {target:.0%}"
                  f" (pooled grasps; mean of the {len(per_family)} families with grasps "
                  f"{np.mean(per_family):.0%}, worst {min(per_family):.0%})")
    print_prior(q, names)


def print_prior(q, names):
    """The top-20 grasps that the wall prior kept (detectors with ``wall_prior.learned``):
    how many per view, the share good, and the views whose good grasps are all the prior's
    (the views it gave a good grasp)."""
    rows = [(k, v) for k, v in q.items() if k[0] in names and v[:, 5].sum() > 0]
    if not rows:
        return
    print("\n## Of them, kept by the wall prior (candidates the hand-made tests dropped)")
    print(f"{'detector':<10} {'cloud':<7} {'family':<9} {'kept/view':>10} {'good':>6} "
          f"{'views whose good grasps are all its':>36}")
    for (name, kind, fam), v in sorted(rows, key=lambda r: (r[0][0], r[0][1],
                                                            shapes.FAMILIES.index(r[0][2]))):
        only = int(((v[:, 0] > 0) & (v[:, 0] == v[:, 4])).sum())
        print(f"{name:<10} {kind:<7} {fam:<9} {v[:, 5].mean():10.1f} "
              f"{v[:, 4].sum() / v[:, 5].sum():6.1%} {only:>16d} of {len(v):<6d}")


def median_ms(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def speed(cases, repeats):
    print("\n## Speed: 2,000-point single-view RoI, one core (torch.set_num_threads(1))")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows = []
    for fam, _mesh, centre, pose, single, *_ in cases[::max(1, len(cases) // 4)]:
        roi, rest = split(single, centre)
        roi = roi[rng.permutation(len(roi))[:2000]]
        for name, cfg in (("float32", AntipodalConfig()),
                          ("float64", AntipodalConfig(compute=ComputeConfig(dtype="float64")))):
            det = AntipodalDetector(cfg)
            ms = median_ms(lambda d=det, r=roi, s=rest, p=pose: d.detect(r, p, scene_points=s),
                           repeats)
            n_out = len(det.detect(roi, pose, scene_points=rest))
            rows.append((fam, name, len(roi), ms, det.last_info, n_out))
    print(f"{'family':<9} {'dtype':<8} {'points':>6} {'ms':>7} {'cand.':>6} {'cand/s':>9} "
          f"{'grasps/s':>9}  stage ms (last call)   [grasps/s: grasps returned per second]")
    for fam, name, n, ms, info, n_out in rows:
        stages = " ".join(f"{k}={v * 1e3:.1f}" for k, v in info.seconds.items())
        print(f"{fam:<9} {name:<8} {n:6d} {ms:7.1f} {info.n_candidates:6d} "
              f"{info.n_candidates / ms * 1e3:9.0f} {n_out / ms * 1e3:9.0f}  {stages}")
    f32 = [r[3] for r in rows if r[1] == "float32"]
    f64 = [r[3] for r in rows if r[1] == "float64"]
    m32, m64 = statistics.median(f32), statistics.median(f64)
    print(f"median float32 {m32:.1f} ms (target <= 50 ms); float64 {m64:.1f} ms "
          f"({m64 / m32:.2f}x)")
    dominant = {}
    for r in rows:
        if r[1] == "float32":
            for k, v in r[4].seconds.items():
                dominant[k] = dominant.get(k, 0.0) + v
    total = sum(dominant.values())
    print("share of time per stage (float32): " + ", ".join(
        f"{k} {v / total:.0%}" for k, v in sorted(dominant.items(), key=lambda kv: -kv[1])))
    naive_baseline(cases[0])
    torch.set_num_threads(threads)


def naive_baseline(case):
    """Score candidates one per call (the same maths, no batching) vs all at once."""
    from gamma.perception.candidates import (
        farthest_point_sampling,
        single_view_frames,
        voxel_downsample,
    )
    from gamma.perception.detector import evaluate_groups
    from gamma.perception.normals import (
        knn_indices,
        masked_pca_normals,
        orient_towards,
        pca_normals,
        voxel_neighbours,
    )

    _, _, centre, pose, single, *_ = case
    roi, _ = split(single, centre)
    roi = roi[np.random.default_rng(0).permutation(len(roi))[:2000]]
    cfg = AntipodalConfig()
    det = AntipodalDetector(cfg)
    P = voxel_downsample(torch.as_tensor(roi, dtype=torch.float32), cfg.surface.voxel_size)
    frames, _ = masked_pca_normals(P, voxel_neighbours(P, cfg.surface.voxel_size,
                                                         cfg.surface.normal_radius))
    normals = orient_towards(frames[:, :, 2], P, torch.as_tensor(pose[:3, 3]).float())
    seeds = farthest_point_sampling(P, cfg.candidates.n_seeds)
    nb = knn_indices(P[seeds], P, cfg.candidates.neighbourhood)
    tangent = pca_normals(P, nb)[0][:, :, 0]
    pos, rot, dep, _ = single_view_frames(P[seeds], normals[seeds], tangent,
                                          cfg.candidates.n_rotations, cfg.candidates.depths)
    grip = det.gripper
    batched = median_ms(lambda: evaluate_groups(P, normals, pos, rot, dep, nb, grip, cfg), 5)
    n_cand = pos.shape[0] * pos.shape[1]
    sample = [(s, c) for s in range(0, pos.shape[0], 4) for c in range(0, pos.shape[1], 6)]

    def loop():
        for s, c in sample:
            evaluate_groups(P, normals, pos[s:s + 1, c:c + 1], rot[s:s + 1, c:c + 1],
                            dep[s:s + 1, c:c + 1], nb[s:s + 1], grip, cfg)

    per_cand = median_ms(loop, 3) / len(sample)
    print(f"candidate scoring: batched {batched:.1f} ms for {n_cand} candidates "
          f"({batched / n_cand * 1e3:.1f} us each); naive one-per-call loop "
          f"{per_cand * 1e3:.0f} us each ({per_cand * n_cand / batched:.0f}x slower)")


def annotation_coverage(meshes):
    print("\n## Annotation: grasps per shape, coverage of an independent denser annotation")
    print(f"{'shape':<12} {'grasps':>7} {'s':>6} {'ref':>6} {'cov 1cm/15deg':>14} "
          f"{'cov 2cm/30deg':>14} {'approach dirs':>14}")
    dense = AnnotationConfig(n_seeds=2 * AnnotationConfig().n_seeds)
    fib = _fibonacci_sphere(200)
    for name, mesh in meshes:
        t = time.perf_counter()
        ann = annotate(mesh, seed=0, cache_dir=False)
        dt = time.perf_counter() - t
        ref = annotate(mesh, seed=1, cache_dir=False, config=dense)
        cov1 = _coverage(ann, ref, 0.01, 15)
        cov2 = _coverage(ann, ref, 0.02, 30)
        # Approach directions (of 200 on the sphere) within 20 degrees of some grasp, ours vs
        # the reference: where the reference can grasp from, can we?
        ours = (fib @ ann.approach.T > np.cos(np.radians(20))).any(1) if len(ann) else 0
        theirs = (fib @ ref.approach.T > np.cos(np.radians(20))).any(1) if len(ref) else 0
        dirs = f"{np.sum(ours & theirs)}/{np.sum(theirs)}"
        print(f"{name:<12} {len(ann):7d} {dt:6.1f} {len(ref):6d} {cov1:14.0%} {cov2:14.0%} "
              f"{dirs:>14}")
    return None


def _fibonacci_sphere(n):
    i = np.arange(n) + 0.5
    phi, z = i * np.pi * (3 - np.sqrt(5)), 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def _coverage(ours, ref, dist, angle_deg) -> float:
    """Fraction of ``ref`` grasps with one of ``ours`` within ``dist`` metres and angle."""
    if len(ref) == 0:
        return float("nan")
    if len(ours) == 0:
        return 0.0
    hit = np.zeros(len(ref), dtype=bool)
    for i in range(0, len(ref), 256):
        d = np.linalg.norm(ref.positions[i:i + 256, None] - ours.positions[None], axis=-1)
        a = grasp_rotation_angle(ref.rotations[i:i + 256, None], ours.rotations[None])
        hit[i:i + 256] = ((d < dist) & (a < np.radians(angle_deg))).any(1)
    return float(hit.mean())


def oracle_noise(cases):
    print("\n## Oracle noise: built-in detector's top grasps vs the annotation, same views")
    pos_err, rot_err, outliers, recall, dups, n_det = [], [], 0, [], [], 0
    det = AntipodalDetector()
    for _, mesh, centre, pose, single, *_ in cases:
        ann = annotate(mesh, seed=0)
        roi, rest = split(single, centre)
        g = det.detect(roi, pose, scene_points=rest)        # all of its top_k
        if len(g) == 0 or len(ann) == 0:
            continue
        n_det += len(g)
        d = np.linalg.norm(g.positions[:, None] - ann.positions[None], axis=-1)
        a = grasp_rotation_angle(g.rotations[:, None], ann.rotations[None])
        # Match: the annotated grasp nearest by 1 cm ~ 10 degrees among those within 2 cm and
        # 30 degrees (GraspSR's 10 cm / 10 degrees would make nearly every grasp a match); an
        # outlier has none within those gates.
        gated = (d < 0.02) & (a < np.radians(30))
        cost = np.where(gated, d / 0.01 + a / np.radians(10), np.inf)
        j = cost.argmin(1)
        ok = np.isfinite(cost[np.arange(len(g)), j])
        outliers += int((~ok).sum())
        pos_err += list(d[np.arange(len(g)), j][ok])
        rot_err += list(np.degrees(a[np.arange(len(g)), j][ok]))
        _, counts = np.unique(j[ok], return_counts=True)
        dups += list(counts - 1)
        vis = OracleDetector(ann).visible(roi)
        if vis.any():
            # Recall of the visible annotation, counted on distinct grasps 2 cm / 30 deg apart.
            va = ann[vis]
            dd = np.linalg.norm(va.positions[:, None] - g.positions[None], axis=-1)
            aa = grasp_rotation_angle(va.rotations[:, None], g.rotations[None])
            recall.append(float(((dd < 0.02) & (aa < np.radians(30))).any(1).mean()))
    if not pos_err:
        print("no matches")
        return
    # The oracle draws per-axis Gaussian positions and one Gaussian angle about a random
    # axis: match the RMS errors.
    p_std = float(np.sqrt(np.mean(np.square(pos_err)) / 3))
    r_std = float(np.sqrt(np.mean(np.square(rot_err))))
    print(f"{n_det} detections: position error median {np.median(pos_err) * 1e3:.1f} mm "
          f"(per-axis std {p_std * 1e3:.1f} mm), rotation error median "
          f"{np.median(rot_err):.1f} deg (RMS {r_std:.1f} deg); outliers "
          f"{outliers / n_det:.0%}; recall of visible annotated grasps "
          f"{np.mean(recall):.0%} (dropout {1 - np.mean(recall):.0%}); duplicates per "
          f"matched annotation {np.mean(dups):.2f}")
    d = OracleConfig()
    print(f"OracleConfig defaults: position_std {d.position_std * 1e3:.1f} mm, rotation_std "
          f"{d.rotation_std_deg:.1f} deg, outlier_rate {d.outlier_rate:.2f}, dropout "
          f"{d.dropout:.2f}, duplicate_rate {d.duplicate_rate:.2f}")


N_SHAPES = 5


def main() -> int:
    global N_SHAPES, WIDTH, ARC_VIEWS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 shapes per family")
    parser.add_argument("--width", type=int, default=WIDTH,
                        help="single-view image width in pixels (the point density: the "
                             "detector's precision falls on sparse clouds; see docs/perception.md)")
    parser.add_argument("--perception", action="store_true",
                        help="single views at the density of the simulator's perception image "
                             "(PickSim.perception_image) at the views' 0.45 m; overrides --width")
    parser.add_argument("--cgn", action="store_true",
                        help="also the learned Contact-GraspNet of cgn-pytorch on the single "
                             "views (optional, gamma.perception.cgn; 3-4 s per view on one core)")
    parser.add_argument("--prior", action="store_true",
                        help="also the built-in detector with its learned wall prior "
                             "(WITH_WALL_PRIOR, the shipped weights) on the single "
                             "views and arcs, named 'prior'")
    parser.add_argument("--arc", type=int, default=0, metavar="N",
                        help="also detect on N views of each shape together (the single view "
                             f"and the N - 1 before it, {ARC_STEP_DEG:g} degrees apart in "
                             "azimuth: gamma.perception.protocol.detect_views, as the "
                             "pipeline's detect_views); 0: off")
    parser.add_argument("--shapes", type=int, default=5,
                        help="shapes per family (5 is quick but noisy: a convex view yields "
                             "only a few grasps; use 30 or more for the convex figure)")
    parser.add_argument("--seed", type=int, nargs="+", default=[2024],
                        help="seeds of the shapes and views, --shapes per family each, pooled "
                             "(2024: the figures quoted in docs/perception.md; the detector's "
                             "defaults were chosen on 2024 7 99 5 11 13 and checked on 17 23 31 "
                             "37 41 43)")
    parser.add_argument("--families", nargs="+", default=list(shapes.FAMILIES),
                        choices=shapes.FAMILIES, help="shape families to measure (default: all)")
    parser.add_argument("--skip", nargs="*", default=[],
                        choices=["quality", "speed", "annotation", "oracle", "full",
                                 "baseline"],
                        help="parts to skip; 'full' and 'baseline' skip the full clouds and the "
                             "baseline detector of the quality part")
    args = parser.parse_args()
    N_SHAPES = 2 if args.quick else args.shapes
    if args.arc < 0:
        parser.error(f"--arc: expected N >= 0, got {args.arc}")
    ARC_VIEWS = args.arc
    WIDTH = perception_width() if args.perception else args.width
    print(f"hardware: {describe('torch')}; shapes seeds {args.seed}; single views "
          f"{WIDTH}x{WIDTH * 3 // 4} px")
    cases = []
    for seed in args.seed:
        rng = np.random.default_rng(seed)
        for fam in shapes.FAMILIES:
            for _ in range(N_SHAPES):
                mesh = shapes.random_shape(fam, rng)
                view = scene(mesh, rng)
                if fam in args.families:  # drawn either way: the other families stay the same
                    cases.append((fam, mesh, *view))
    if "quality" not in args.skip:
        base = AntipodalConfig(visibility=VisibilityConfig(occlusion_check=False),
                               scoring=ScoringConfig(friction_max=1.0))
        detectors = {
            "single": {"built-in": AntipodalDetector(), "baseline": AntipodalDetector(base)},
            "full": {"built-in": AntipodalDetector(FULL_CLOUD),
                     "baseline": AntipodalDetector(dataclasses.replace(
                         FULL_CLOUD, scoring=ScoringConfig(friction_max=1.0)))},
        }
        if args.prior:
            detectors["single"]["prior"] = AntipodalDetector(WITH_WALL_PRIOR)
        if args.arc:
            detectors["arc"] = dict(detectors["single"])
        if "full" in args.skip:
            detectors["full"] = {}
        if "baseline" in args.skip:
            for kind in detectors.values():
                kind.pop("baseline", None)
        if args.cgn:
            from gamma.perception.cgn import ContactGraspNetDetector

            detectors["single"]["cgn"] = FullOpening(ContactGraspNetDetector())
        t = time.perf_counter()
        q = quality(cases, detectors)
        print_quality(q, [n for n in ("built-in", "prior", "baseline", "cgn")
                          if n in detectors["single"]])
        what = "baseline: no occlusion check, friction up to 1.0; " \
            if "baseline" in detectors["single"] else ""
        print(f"({what}{time.perf_counter() - t:.0f} s)")
    if "speed" not in args.skip:
        # the first 4 * N cases: the first seed's box to convex (or its first --families)
        speed(cases[:4 * N_SHAPES], 5 if args.quick else 15)
    if "annotation" not in args.skip:
        meshes = [(f"{c[0]}-{i % N_SHAPES}", c[1]) for i, c in enumerate(cases[:4 * N_SHAPES])]
        annotation_coverage(meshes[::N_SHAPES] if args.quick else meshes[::max(1, N_SHAPES // 2)])
    if "oracle" not in args.skip:
        oracle_noise(cases)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
