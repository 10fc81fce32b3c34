"""Contact-GraspNet (the PyPI package cgn-pytorch 0.4.3) as a ``GraspDetector``.

cgn-pytorch is a PyTorch port of Contact-GraspNet (Sundermeyer et al., ICRA 2021) with
weights trained on ACRONYM table-top scenes for a Franka Panda hand; its wheel ships them
(``cgn_pytorch/checkpoints/current.pth``). It is optional: install it without its
dependencies, whose metadata pins old torch / numpy / scipy versions::

    pip install --no-deps cgn-pytorch==0.4.3

It also needs PyYAML (``pip install pyyaml``; gamma's ``cluster`` extra brings it) and trimesh
(a gamma dependency), and imports three packages this adapter supplies while it imports it, so
that they need not be installed:

- ``torch_geometric`` (and through it torch-cluster's compiled kernels): ``fps``,
  ``radius``, ``knn_interpolate``, ``global_max_pool`` and ``PointNetConv``, provided in
  plain torch by ``gamma.perception.graph_ops``;
- ``meshcat`` (visualization only): a stub whose use raises, when meshcat is not installed;
- ``importlib_resources``: the standard library's ``importlib.resources``, when the backport
  is not installed.

These stand-ins are in ``sys.modules`` only while cgn_pytorch is imported, then removed, so
the rest of the process never sees them. ``import gamma.perception.cgn`` imports neither torch
nor cgn_pytorch; constructing a ``ContactGraspNetDetector`` does.

Frames. The network was trained on whole-scene clouds (about 20,000 points) in a
gravity-aligned frame (z up, the table's frame in ACRONYM) centred at the cloud's mean, not in
the camera frame (its README: "put the pointcloud in the world frame and center it"). The
adapter therefore moves the camera-frame cloud into such a frame (``frame="gravity"``: z along
the caller's ``up``, x the camera's image-right axis made horizontal, origin at the mean),
runs the network and moves the grasps back; ``frame="camera"`` (the OpenCV optical frame,
centred at the mean) is the choice of the original TensorFlow Contact-GraspNet and is kept for
comparison only: on the package's three example scenes 76-88% of the grasps (confidence >= 0.5)
match a ground-truth grasp in the gravity frame, 0-7% in the camera frame.

Grasp poses. For each contact point ``c`` on the observed surface the network predicts the
closing ("baseline") direction ``b`` from ``c`` towards the other contact, an approach
direction ``a`` orthogonal to it and the distance ``w`` between the two contacts (the object's
thickness there, trained on ACRONYM's finger-contact distances; the gripper must open wider);
cgn-pytorch's ``build_6d_grasps`` makes the pose
``[x = b, y = a x b, z = a]`` with origin ``c + (w / 2) b - 0.1034 a``: the Panda hand's base,
0.1034 m behind the middle of the two contacts (its finger pads' centres, see the gripper
control points ``panda_gripper_coords.yaml``: pads at x = +-0.0399, z = 0.1034; tips at z =
0.1122). That is ``CONTACT_GRASPNET_POSES`` (z approach, x closing, offset 0.1034 m) of
``gamma.perception.adapters``, so ``PoseScoreDetector`` turns them into gamma grasps: approach
= the pose's z, closing = its x, height = approach x closing, position = the contact midpoint.
The network's ``w`` can be negative; the widths it returns (and the adapter's) are clipped to
[0, 0.08] m, while its pose keeps the raw ``w``, so a grasp of width 0 has its grasp point
``|w| / 2`` (median 2.5 mm, at most 1.6 cm on the example scenes) outside the visible contact.
"""

from __future__ import annotations

import importlib
import importlib.resources
import importlib.util
import sys
import threading
import types
import warnings
from pathlib import Path

import numpy as np

from gamma.geometry.transforms import check_pose, invert_pose, transform_points
from gamma.grasps.grasp_set import GraspSet
from gamma.perception.adapters import (
    CONTACT_GRASPNET_POSES,
    PoseScoreDetector,
    _check_counts,
)
from gamma.perception.protocol import clean_points

#: The command that installs the optional detector (never let pip resolve its dependencies).
INSTALL_COMMAND = "pip install --no-deps cgn-pytorch==0.4.3"

#: The gripper depth cgn-pytorch was trained with: the distance from the Panda hand's base
#: (the pose origin) to the finger pads' centres along the approach axis, metres.
GRIPPER_DEPTH = 0.1034
#: ``gripper_width`` its training passed to the network, which clamps the predicted opening to
#: at most half of it (0.08 m, the Panda's largest opening). cgn_pytorch.inference's default of
#: 0.08 would clamp at 0.04 m and move the grasp centres; the adapter uses the training value.
TRAINING_GRIPPER_WIDTH = 0.16
#: How far the Panda's finger tips reach past the contact midpoint along the approach axis
#: (tips at z = 0.112204, pads' centres at z = 0.1034 in cgn-pytorch's control points),
#: metres: the grasps' ``depths`` (GraspNet's field).
FINGERTIP_DEPTH = 0.112204 - GRIPPER_DEPTH

#: pip names of the modules cgn-pytorch imports that gamma does not stand in for.
_PIP_NAMES = {"yaml": "pyyaml", "trimesh": "trimesh", "tqdm": "tqdm", "scipy": "scipy"}

FRAMES = ("gravity", "camera")
CENTERS = ("roi", "all")

_IMPORT_LOCK = threading.Lock()
_CGN = None   # types.SimpleNamespace of the imported cgn_pytorch modules


def cgn_available() -> bool:
    """Whether cgn-pytorch is installed (without importing it)."""
    return importlib.util.find_spec("cgn_pytorch") is not None


class _Stub(types.ModuleType):
    """Stand-in for an optional visualization package: any attribute use raises ImportError."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        raise ImportError(f"{self.__name__} is not installed: cgn-pytorch's visualization "
                          f"({self.__name__}.{name}) needs it; gamma's adapter does not")


def _stand_ins() -> dict[str, types.ModuleType]:
    """The modules put in ``sys.modules`` while cgn_pytorch is imported."""
    from gamma.perception import graph_ops

    pyg = types.ModuleType("torch_geometric")
    pyg.__doc__ = "gamma's plain-torch stand-in for the torch_geometric symbols cgn-pytorch uses"
    nn = types.ModuleType("torch_geometric.nn")
    conv = types.ModuleType("torch_geometric.nn.conv")
    for name in ("fps", "radius", "knn", "knn_interpolate", "global_max_pool", "PointNetConv"):
        setattr(nn, name, getattr(graph_ops, name))
    conv.PointNetConv = graph_ops.PointNetConv
    pyg.nn, nn.conv = nn, conv
    mods = {"torch_geometric": pyg, "torch_geometric.nn": nn, "torch_geometric.nn.conv": conv}
    if importlib.util.find_spec("meshcat") is None:
        meshcat, geometry = _Stub("meshcat"), _Stub("meshcat.geometry")
        object.__setattr__(meshcat, "geometry", geometry)
        mods.update({"meshcat": meshcat, "meshcat.geometry": geometry})
    if importlib.util.find_spec("importlib_resources") is None:
        mods["importlib_resources"] = importlib.resources
    return mods


def import_cgn_pytorch() -> types.SimpleNamespace:
    """Import cgn_pytorch with gamma's stand-ins (once per process; thread-safe).

    Returns:
        namespace with ``package`` (cgn_pytorch), ``CGN`` (the network class),
        ``config_utils``, ``pointnet2`` and ``graph_backend`` ("gamma" when cgn_pytorch runs
        on ``gamma.perception.graph_ops``, "torch_geometric" when it had already been imported
        elsewhere with the real package).

    Raises:
        ImportError: naming ``INSTALL_COMMAND`` when cgn-pytorch is not installed, or the
            missing module when one of its other imports fails.
    """
    global _CGN
    with _IMPORT_LOCK:
        if _CGN is not None:
            return _CGN
        if not cgn_available():
            raise ImportError("ContactGraspNetDetector needs the optional package cgn-pytorch: "
                              f"install it with `{INSTALL_COMMAND}` (never without --no-deps: "
                              "its metadata pins torch 2.1.1, numpy 1.26.2 and scipy 1.11.4)")
        import torch  # noqa: F401  (fail here, clearly, if torch itself is broken)

        already = "cgn_pytorch" in sys.modules
        mods = _stand_ins()
        saved = {name: sys.modules.get(name) for name in mods}
        try:
            sys.modules.update(mods)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                package = importlib.import_module("cgn_pytorch")
                net = importlib.import_module("cgn_pytorch.contact_graspnet")
                pointnet2 = importlib.import_module("cgn_pytorch.pointnet2")
                config_utils = importlib.import_module("cgn_pytorch.util.config_utils")
        except ModuleNotFoundError as e:
            hint = _PIP_NAMES.get((e.name or "").split(".")[0], e.name)
            raise ImportError(f"cgn_pytorch could not be imported: module {e.name!r} is "
                              f"missing: `pip install {hint}` (cgn-pytorch itself: "
                              f"`{INSTALL_COMMAND}`)") from e
        finally:
            for name, module in saved.items():
                if module is None:
                    sys.modules.pop(name, None)
                else:
                    sys.modules[name] = module
        from gamma.perception import graph_ops

        backend = "gamma" if pointnet2.fps is graph_ops.fps else "torch_geometric"
        if already and backend != "gamma":
            warnings.warn("cgn_pytorch was imported before gamma's adapter: it runs on the "
                          "installed torch_geometric, not gamma.perception.graph_ops",
                          stacklevel=2)
        _CGN = types.SimpleNamespace(package=package, CGN=net.CGN, config_utils=config_utils,
                                     pointnet2=pointnet2, graph_backend=backend)
        return _CGN


_MODELS: dict = {}   # (checkpoint path, device) -> network in eval mode, shared by detectors


def _load_model(checkpoint: Path, device):
    """The cgn-pytorch network with ``checkpoint``'s weights on ``device`` (loaded once)."""
    import torch

    cgn = import_cgn_pytorch()
    key = (str(checkpoint.resolve()), str(device))
    with _IMPORT_LOCK:
        if key in _MODELS:
            return _MODELS[key]
    config = cgn.config_utils.load_config()
    model = cgn.CGN(config, device)
    state = torch.load(checkpoint, map_location=device, weights_only=True)
    if not isinstance(state, dict) or "state_dict" not in state:
        raise ValueError(f"checkpoint: {checkpoint} has no 'state_dict'")
    try:
        model.load_state_dict(state["state_dict"])
    except RuntimeError as e:
        raise ValueError(f"checkpoint: {checkpoint} does not fit cgn-pytorch's network: {e}"
                         ) from e
    model = model.to(device).eval()
    with _IMPORT_LOCK:
        return _MODELS.setdefault(key, model)


def _check_choice(value, choices, name: str) -> str:
    if value not in choices:
        raise ValueError(f"{name}: expected one of {choices}, got {value!r}")
    return value


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def gravity_frame(up_cam) -> np.ndarray:
    """(3, 3) rotation ``R_camera_net`` of the network's gravity-aligned frame.

    Columns, in the OpenCV camera frame: x = the camera's image-right axis (or, when that is
    within 45 degrees of vertical, its image-down axis) with its ``up`` component removed;
    z = ``up``; y = z x x.

    Args:
        up_cam: (3,) the up direction (opposite to gravity) in the camera frame, unit length.
    """
    up = np.asarray(up_cam, dtype=np.float64)
    axes = np.eye(3)[:2] - np.outer(np.eye(3)[:2] @ up, up)   # camera x, y made horizontal
    h = axes[int(np.argmax(np.linalg.norm(axes, axis=1)))]
    x = h / np.linalg.norm(h)
    return np.stack([x, np.cross(up, x), up], axis=1)


class ContactGraspNetDetector:
    """cgn-pytorch's pretrained Contact-GraspNet as a ``GraspDetector`` (world frame in and out).

    Per ``detect`` call: the RoI points (and the scene points as context, when given) are
    moved into the camera frame, then the network frame (``frame``); at most ``max_points`` of
    them (all RoI points first, the scene's at random to fill up) are shuffled with ``seed``
    (cgn-pytorch was trained on randomly ordered clouds, and its neighbourhoods keep the first
    64 points in index order); ``num_centers`` contact candidates are picked by farthest point
    sampling; the network predicts one grasp per candidate; those with confidence
    (``sigmoid`` of its score) >= ``threshold`` are returned in the world frame, best first.
    The same inputs and seed give the same grasps (the network's inner samplings draw from
    torch's generator, seeded with ``seed`` inside the call and restored after it).

    Args:
        checkpoint: path of a cgn-pytorch checkpoint (a dict with ``state_dict``); None: the
            weights in the wheel.
        threshold: least confidence in [0, 1] (cgn-pytorch's ``inference`` uses 0.5, its
            ``eval.py`` demo 0.9).
        top_k: keep the best this many (None: all).
        min_points: RoI clouds with fewer finite points give an empty set.
        max_points: network input size (20,000 in training).
        num_centers: contact candidates (2,048 in training); fewer when the cloud is smaller.
        frame: "gravity" (what the network was trained in; needs ``up``) or "camera".
        up: (3,) world-frame direction opposite to gravity (gamma's worlds are z-up).
        centers: "roi" (candidates sampled on the RoI points, the rest are context) or "all"
            (sampled over the whole input as in training, then only those on RoI points kept).
        seed: seed of the subsampling, the shuffle and the samplings.
        device: torch device for the network ("cpu", "cuda", ...).

    Attributes:
        n_nonfinite: non-finite RoI rows dropped by the last call.
        n_scene_nonfinite: non-finite ``scene_points`` rows dropped by the last call.
        last_info: dict of the last call's counts (input points, RoI points, candidates,
            grasps above threshold, non-finite predictions dropped).

    Raises:
        ImportError: when cgn-pytorch is not installed (naming ``INSTALL_COMMAND``).
        ValueError: for out-of-range arguments or a checkpoint that does not fit the network.
    """

    def __init__(self, checkpoint=None, *, threshold: float = 0.5, top_k: int | None = None,
                 min_points: int = 30, max_points: int = 20000, num_centers: int = 2048,
                 frame: str = "gravity", up=(0.0, 0.0, 1.0), centers: str = "roi",
                 seed: int = 0, device="cpu"):
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.number)) \
                or not 0.0 <= float(threshold) <= 1.0:
            raise ValueError(f"threshold: expected a number in [0, 1], got {threshold!r}")
        _check_counts(min_points, top_k)
        self.threshold, self.top_k, self.min_points = float(threshold), top_k, min_points
        self.max_points = _check_int(max_points, "max_points", 1)
        self.num_centers = _check_int(num_centers, "num_centers", 1)
        self.frame = _check_choice(frame, FRAMES, "frame")
        self.centers = _check_choice(centers, CENTERS, "centers")
        self.seed = _check_int(seed, "seed", 0)
        up = np.asarray(up, dtype=np.float64)
        if up.shape != (3,) or not np.all(np.isfinite(up)) or np.linalg.norm(up) < 1e-9:
            raise ValueError(f"up: expected a finite non-zero 3-vector, got {up.tolist()}")
        self.up = up / np.linalg.norm(up)
        self.n_nonfinite = self.n_scene_nonfinite = 0
        self.last_info: dict = {}

        cgn = import_cgn_pytorch()
        import torch

        self.graph_backend = cgn.graph_backend
        self.device = torch.device(device)
        if checkpoint is None:
            checkpoint = Path(cgn.package.__file__).parent / "checkpoints" / "current.pth"
        self.checkpoint = Path(checkpoint)
        if not self.checkpoint.is_file():
            raise ValueError(f"checkpoint: no file at {self.checkpoint}")
        self.model = _load_model(self.checkpoint, self.device)

    # -- the protocol -------------------------------------------------------------------------

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """Detect grasps on the RoI (``GraspDetector.detect``).

        Args:
            points: (N, 3) RoI points, world frame, metres; non-finite rows are dropped
                (``n_nonfinite``); fewer than ``min_points`` finite rows give an empty set.
            camera_pose: (4, 4) ``T_world_camera`` of the OpenCV optical frame (x right,
                y down, z forward), a rigid transform.
            scene_points: (M, 3) the rest of the observed cloud, world frame, metres, or None.
                Given, it is the network's context (its grasps are only sought on ``points``).

        Returns:
            World-frame GraspSet, best first: scores = confidences in [threshold, 1];
            positions the middles of the predicted contact pairs; ``widths`` the predicted
            distances between the contacts, metres, clipped to [0, 0.08] (open the gripper
            wider than that); ``depths`` ``FINGERTIP_DEPTH``.

        Raises:
            ValueError / TypeError: for a malformed ``points``, ``scene_points`` or
                ``camera_pose`` (wrong shape, not rigid), naming the argument.
        """
        pose = check_pose(camera_pose, "camera_pose")
        if pose.shape != (4, 4):
            raise ValueError(f"camera_pose: expected shape (4, 4), got {pose.shape}")
        scene_cam = np.zeros((0, 3))
        self.n_scene_nonfinite = 0
        if scene_points is not None:
            scene, _, self.n_scene_nonfinite = clean_points(scene_points, "scene_points")
            scene_cam = transform_points(invert_pose(pose), scene)
        up_cam = pose[:3, :3].T @ self.up
        self.last_info = {}
        inner = PoseScoreDetector(lambda cam: self._camera_frame_grasps(cam, scene_cam, up_cam),
                                  CONTACT_GRASPNET_POSES, self.min_points, self.top_k)
        grasps = inner.detect(points, pose)
        self.n_nonfinite = inner.n_nonfinite
        if not len(grasps):
            return grasps
        return GraspSet(grasps.quaternions, grasps.positions, grasps.scores,
                        widths=grasps.widths, depths=np.full(len(grasps), FINGERTIP_DEPTH))

    # -- the network, camera frame in and out -------------------------------------------------

    def network_frame(self, cloud_cam: np.ndarray, up_cam) -> np.ndarray:
        """(4, 4) ``T_camera_net`` for a camera-frame cloud: origin at its mean, axes by
        ``frame`` (``gravity_frame(up_cam)`` or the camera's)."""
        T = np.eye(4)
        T[:3, 3] = cloud_cam.mean(axis=0)
        if self.frame == "gravity":
            T[:3, :3] = gravity_frame(up_cam)
        return T

    def _camera_frame_grasps(self, roi_cam, scene_cam, up_cam):
        """PoseScoreDetector's model: (K, 4, 4) camera-frame poses, (K,) scores, (K,) widths."""
        rng = np.random.default_rng(self.seed)
        roi = np.asarray(roi_cam, dtype=np.float64).reshape(-1, 3)
        if not len(roi):
            self.last_info = {"n_input": 0, "n_roi": 0, "n_centers": 0}
            return np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0)
        if len(roi) > self.max_points:
            roi = roi[np.sort(rng.choice(len(roi), self.max_points, replace=False))]
        budget = self.max_points - len(roi)
        scene = scene_cam
        if len(scene) > budget:
            scene = scene[np.sort(rng.choice(len(scene), budget, replace=False))]
        cloud = np.concatenate([roi, scene], axis=0)
        is_roi = np.arange(len(cloud)) < len(roi)
        perm = rng.permutation(len(cloud))
        cloud, is_roi = cloud[perm], is_roi[perm]
        T_cam_net = self.network_frame(cloud, up_cam)
        net = transform_points(invert_pose(T_cam_net), cloud).astype(np.float32)
        _, poses, conf, widths, centres = self.run_network(net, is_roi)
        keep = conf >= self.threshold
        if self.centers == "all":
            keep &= is_roi[centres]
        finite = np.all(np.isfinite(poses.reshape(len(poses), -1)), axis=1) \
            & np.isfinite(conf) & np.isfinite(widths)
        self.last_info = {"n_input": len(cloud), "n_roi": int(is_roi.sum()),
                          "n_centers": len(centres), "n_above_threshold": int(keep.sum()),
                          "n_nonfinite_predictions": int((~finite).sum())}
        keep &= finite
        poses_cam = T_cam_net @ poses[keep].astype(np.float64)
        return poses_cam, conf[keep].astype(np.float64), widths[keep].astype(np.float64)

    def run_network(self, cloud_net: np.ndarray, candidates: np.ndarray | None = None):
        """Run cgn-pytorch on a cloud already in the network frame.

        Args:
            cloud_net: (n, 3) float32 points, metres, gravity-aligned and centred (as trained).
            candidates: (n,) bool, which points may be contact candidates (used with
                ``centers="roi"``), or None for all.

        Returns:
            contacts: (c, 3) float32 contact points (the candidates' positions).
            poses: (c, 4, 4) float32 grasp poses in cgn-pytorch's convention, network frame.
            conf: (c,) float32 confidences in [0, 1].
            widths: (c,) float32 predicted contact distances, metres, clipped to [0, 0.08].
            centres: (c,) int64 indices of the candidates in ``cloud_net``.
        """
        import torch

        from gamma.perception.graph_ops import fps

        cloud_net = np.ascontiguousarray(cloud_net, dtype=np.float32)
        n = len(cloud_net)
        pos = torch.from_numpy(cloud_net).to(self.device)
        pool = np.arange(n)
        if self.centers == "roi" and candidates is not None:
            pool = np.flatnonzero(candidates)
        with torch.no_grad(), torch.random.fork_rng(devices=[]), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)   # cgn-pytorch's torch.cross(a, b)
            torch.manual_seed(self.seed)
            sub = torch.from_numpy(pool).to(self.device)
            centres = sub[fps(pos[sub], None, num_samples=min(self.num_centers, len(pool)))]
            batch = torch.zeros(n, dtype=torch.long, device=self.device)
            points, poses, score, width, _, _ = self.model(
                pos[:, 3:], pcd_poses=pos, batch=batch, idxs=centres,
                gripper_depth=GRIPPER_DEPTH, gripper_width=TRAINING_GRIPPER_WIDTH)
            conf = torch.sigmoid(score)
        return (points.reshape(-1, 3).cpu().numpy(), poses.reshape(-1, 4, 4).cpu().numpy(),
                conf.reshape(-1).cpu().numpy(), width.reshape(-1).cpu().numpy(),
                centres.cpu().numpy())
