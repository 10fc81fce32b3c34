"""``GraspSet``: a batch of 6-DoF parallel-jaw grasps, the project's interchange type.

A grasp's rotation has the GraspNet-1Billion axes as columns: x = approach (from the palm
towards the object), y = closing (the direction the fingers move), z = height. Its position
is the grasp point between the fingers, metres, in the frame the set is expressed in
(world frame unless a docstring says otherwise).

GraspNet ``GraspGroup`` arrays are (N, 17) float arrays
``[score, width, height, depth, R (3x3, row-major), t (3), object_id]``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path

import numpy as np

from gamma.geometry.arrays import as_array, real_array
from gamma.geometry.conventions import graspnet_rotation_to_quat, quat_to_graspnet_rotation
from gamma.geometry.rotations import matrix_to_quat, quat_multiply, quat_norm, quat_to_matrix
from gamma.geometry.transforms import check_pose, check_rotation

#: Values written to GraspNet arrays for fields a GraspSet does not carry (GraspNet's usual
#: gripper: 2 cm finger height, 2 cm approach depth; object id -1 = unknown).
GRASPNET_DEFAULT_WIDTH = 0.08
GRASPNET_DEFAULT_HEIGHT = 0.02
GRASPNET_DEFAULT_DEPTH = 0.02
GRASPNET_DEFAULT_OBJECT_ID = -1

_OPTIONAL = ("widths", "heights", "depths", "object_ids", "support")
_INTEGER = ("object_ids", "support")

#: Largest score a GraspSet accepts. Detector scores are in [0, 1] (``GraspDetector``); fused
#: scores are sums that grow by at most one detector score per merged prediction, so 1e6
#: leaves room for a million merges while sums over a map, mean scores and the exp(-s) of D_gg
#: (Eq. (7)) stay finite. The fusion map saturates its sums at this value and counts it
#: (``UpdateStats.n_saturated``).
MAX_SCORE = 1e6

#: Quaternions with a smaller norm are refused: their direction is noise, not a rotation.
MIN_QUATERNION_NORM = 1e-9


def _rows(x, width: int, name: str) -> np.ndarray:
    """``real_array`` of ``x``; an empty input becomes (0, width)."""
    a = real_array(x, name)
    return a.reshape(0, width) if a.size == 0 else a


def _int_array(x, name: str) -> np.ndarray:
    """A new int64 array of ``x``: integers in the int64 range, or floats holding such integers
    (GraspNet arrays and files store ids as floats). NaN, inf, 1.5, 1e30 or 2**63 would
    otherwise become INT64_MIN, truncate or wrap."""
    a = as_array(x, name)
    kind = a.dtype.kind
    if kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{name}: must be in the int64 range, max is {a.max()}")
    if kind in "iu":
        return a.astype(np.int64)
    if kind != "f":
        raise TypeError(f"{name}: expected integers in the int64 range (or floats holding "
                        f"them), got dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)) or np.any(a != np.rint(a)):
        raise ValueError(f"{name}: must be finite integers")
    if a.size and (a.min() < -(2.0**63) or a.max() >= 2.0**63):
        raise ValueError(f"{name}: must be in the int64 range [-2**63, 2**63), got values in "
                         f"[{a.min():g}, {a.max():g}]")
    return a.astype(np.int64)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class GraspSet:
    """N grasps with orientation, position, score and optional per-grasp attributes.

    Every array is a private read-only copy: a GraspSet cannot change after construction, so
    the fusion map and other consumers can trust what they were given. Copy an array
    (``g.positions.copy()``, or ``torch.tensor(g.positions)`` rather than ``torch.as_tensor``,
    which cannot share read-only memory) to modify it and build a new set.

    Attributes:
        quaternions: (N, 4) float64 unit quaternions (w, x, y, z); columns of the rotation are
            approach, closing and height axes. Normalized on construction (overflow-free: any
            finite norm of at least ``MIN_QUATERNION_NORM`` is accepted).
        positions: (N, 3) float64 grasp points, metres.
        scores: (N,) float64 quality scores in [0, ``MAX_SCORE``] (detector scores are in
            [0, 1]; fused scores are sums and grow with every merge).
        widths: (N,) float64 gripper opening in metres, or None.
        heights: (N,) float64 finger height in metres (GraspNet field), or None.
        depths: (N,) float64 approach depth in metres (GraspNet field), or None.
        object_ids: (N,) int64 object ids (GraspNet field, may be negative), or None.
        support: (N,) int64 number of distinct fusion updates (frames) merged into each grasp,
            for fused grasps; None otherwise.

    Raises:
        ValueError: on mismatched or ragged shapes, non-finite values, (near) zero-norm
            quaternions, scores outside [0, MAX_SCORE], negative widths/heights/depths/support
            or integer fields that are not int64 integers, naming the offending argument.
        TypeError: on arrays of strings, dates, complex numbers, bools or objects, naming the
            argument.
    """

    quaternions: np.ndarray
    positions: np.ndarray
    scores: np.ndarray
    widths: np.ndarray | None = None
    heights: np.ndarray | None = None
    depths: np.ndarray | None = None
    object_ids: np.ndarray | None = None
    support: np.ndarray | None = None

    def __post_init__(self):
        q = _rows(self.quaternions, 4, "quaternions")
        if q.ndim != 2 or q.shape[1] != 4:
            raise ValueError(f"quaternions: expected shape (N, 4), got {q.shape}")
        n = q.shape[0]
        p = _rows(self.positions, 3, "positions")
        if p.shape != (n, 3):
            raise ValueError(f"positions: expected shape ({n}, 3), got {p.shape}")
        s = real_array(self.scores, "scores")
        if s.shape != (n,):
            raise ValueError(f"scores: expected shape ({n},), got {s.shape}")
        for name, arr in (("quaternions", q), ("positions", p), ("scores", s)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: contains NaN or infinite values")
        norm = quat_norm(q) if n else np.zeros(0)
        if np.any(norm < MIN_QUATERNION_NORM):
            raise ValueError(f"quaternions: contains zero-norm quaternions (norm < "
                             f"{MIN_QUATERNION_NORM:g}), row {int(np.argmin(norm))}")
        if n and s.min() < 0:
            raise ValueError(f"scores: must be non-negative (in [0, {MAX_SCORE:g}]), min is "
                             f"{s.min():g}")
        if n and s.max() > MAX_SCORE:
            raise ValueError(f"scores: must be at most MAX_SCORE = {MAX_SCORE:g} (detector "
                             f"scores are in [0, 1]), max is {s.max():g}")
        if n:
            # Rows already unit to rounding are kept bit for bit: dividing again would move them
            # by an ulp on every derived set (indexing, transform, load), so a save/load round
            # trip would not be lossless.
            q = np.where(np.abs(norm - 1.0)[:, None] <= 1e-12, q, q / norm[:, None])
        object.__setattr__(self, "quaternions", _frozen(q))
        object.__setattr__(self, "positions", _frozen(p))
        object.__setattr__(self, "scores", _frozen(s))
        for name in _OPTIONAL:
            value = getattr(self, name)
            if value is None:
                continue
            a = _int_array(value, name) if name in _INTEGER else real_array(value, name)
            if a.shape != (n,):
                raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
            if a.dtype == np.float64 and not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: contains NaN or infinite values")
            if np.any(a < 0) and name != "object_ids":
                raise ValueError(f"{name}: must be non-negative")
            object.__setattr__(self, name, _frozen(a))

    def __reduce__(self):
        # Through the constructor, so that unpickled and copied sets are validated and
        # read-only too (numpy unpickles arrays writable).
        return (type(self), tuple(getattr(self, f.name) for f in fields(self)))

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def empty(cls) -> GraspSet:
        """A set of zero grasps."""
        return cls(np.zeros((0, 4)), np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def from_matrices(cls, rotations, positions, scores, **optional) -> GraspSet:
        """Build from rotation matrices.

        Args:
            rotations: (N, 3, 3) proper rotations (columns approach, closing, height);
                checked by ``check_rotation``, so zero, scaled or reflection matrices raise.
            positions: (N, 3) grasp points, metres.
            scores: (N,) scores in [0, MAX_SCORE].
            **optional: the optional (N,) fields of ``GraspSet``.
        """
        rotations = real_array(rotations, "rotations")
        if rotations.size == 0:
            return cls(np.zeros((0, 4)), positions, scores, **optional)
        if rotations.ndim != 3:
            raise ValueError(f"rotations: expected shape (N, 3, 3), got {rotations.shape}")
        return cls(matrix_to_quat(check_rotation(rotations, "rotations")), positions, scores,
                   **optional)

    @classmethod
    def concatenate(cls, sets) -> GraspSet:
        """Join grasp sets; an optional field is kept only if every non-empty set has it."""
        sets = [s for s in sets if len(s)]
        if not sets:
            return cls.empty()
        kwargs = {}
        for f in fields(cls):
            values = [getattr(s, f.name) for s in sets]
            if f.name in _OPTIONAL and any(v is None for v in values):
                if any(v is not None for v in values):
                    raise ValueError(
                        f"{f.name}: present in some sets and missing in others; "
                        "drop it or fill it before concatenating")
                continue
            kwargs[f.name] = np.concatenate(values)
        return cls(**kwargs)

    # -- GraspNet interchange -----------------------------------------------------------------

    @classmethod
    def from_graspnet_array(cls, array) -> GraspSet:
        """Build from a GraspNet ``GraspGroup`` array.

        Args:
            array: (N, 17) ``[score, width, height, depth, R row-major (9), t (3), object_id]``
                in the frame the detector reported (usually the camera frame).

        Returns:
            GraspSet with widths, heights, depths and object_ids filled.

        Raises:
            ValueError: naming ``array``, for a wrong shape, non-finite entries or rotation
                entries that are not a proper rotation (zero, scaled, reflection; see
                ``check_rotation``): such rows would otherwise become some arbitrary
                orientation.
        """
        a = _rows(array, 17, "array")
        if a.ndim != 2 or a.shape[1] != 17:
            raise ValueError(f"array: expected GraspNet shape (N, 17), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("array: contains NaN or infinite values")
        if len(a):
            check_rotation(a[:, 4:13].reshape(-1, 3, 3), "array (columns 4:13, row-major R)")
        q = graspnet_rotation_to_quat(a[:, 4:13]) if len(a) else np.zeros((0, 4))
        # Ids are stored as floats: round off float noise, then the constructor checks that
        # they are integers in the int64 range.
        return cls(q, a[:, 13:16], a[:, 0], widths=a[:, 1], heights=a[:, 2], depths=a[:, 3],
                   object_ids=np.rint(a[:, 16]))

    def to_graspnet_array(self) -> np.ndarray:
        """(N, 17) GraspNet ``GraspGroup`` array; missing fields take GRASPNET_DEFAULT_* values."""
        n = len(self)
        out = np.empty((n, 17), dtype=np.float64)
        out[:, 0] = self.scores
        out[:, 1] = self.widths if self.widths is not None else GRASPNET_DEFAULT_WIDTH
        out[:, 2] = self.heights if self.heights is not None else GRASPNET_DEFAULT_HEIGHT
        out[:, 3] = self.depths if self.depths is not None else GRASPNET_DEFAULT_DEPTH
        out[:, 4:13] = quat_to_graspnet_rotation(self.quaternions) if n else 0.0
        out[:, 13:16] = self.positions
        out[:, 16] = self.object_ids if self.object_ids is not None else GRASPNET_DEFAULT_OBJECT_ID
        return out

    # -- access -------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self.quaternions.shape[0]

    def __getitem__(self, index) -> GraspSet:
        """Index with an int, slice, integer array or (N,) bool mask; always returns a GraspSet."""
        if isinstance(index, (int, np.integer)):
            index = [index]
        index = np.asarray(index) if not isinstance(index, slice) else index
        if isinstance(index, np.ndarray) and index.dtype == bool and index.shape != (len(self),):
            raise ValueError(f"index: bool mask must have shape ({len(self)},), got {index.shape}")
        return self._map(lambda a: a[index])

    def _map(self, fn) -> GraspSet:
        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        return GraspSet(**{k: (None if v is None else fn(v)) for k, v in kwargs.items()})

    @cached_property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) read-only rotation matrices; columns approach, closing, height (computed
        once per set: the set cannot change)."""
        return _frozen(quat_to_matrix(self.quaternions) if len(self) else np.zeros((0, 3, 3)))

    @property
    def approach(self) -> np.ndarray:
        """(N, 3) unit approach axes (palm towards object)."""
        return self.rotations[:, :, 0]

    @property
    def closing(self) -> np.ndarray:
        """(N, 3) unit closing axes."""
        return self.rotations[:, :, 1]

    def transform(self, pose) -> GraspSet:
        """Express the grasps in another frame.

        Args:
            pose: (4, 4) ``T_new_old``, e.g. ``T_world_camera`` to bring camera-frame grasps into
                the world frame.

        Returns:
            GraspSet with rotated quaternions and transformed positions; other fields unchanged.
        """
        pose = check_pose(pose)
        if pose.shape != (4, 4):
            raise ValueError(f"pose: expected shape (4, 4), got {pose.shape}")
        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        if len(self):
            q_pose = matrix_to_quat(pose[:3, :3])
            kwargs["quaternions"] = quat_multiply(q_pose, self.quaternions)
            kwargs["positions"] = self.positions @ pose[:3, :3].T + pose[:3, 3]
        return GraspSet(**kwargs)

    def sorted_by_score(self) -> GraspSet:
        """The same grasps, best score first (stable)."""
        return self[np.argsort(-self.scores, kind="stable")]

    # -- files --------------------------------------------------------------------------------

    def arrays(self) -> dict[str, np.ndarray]:
        """Every field that is set, by name: what a ``.npz`` file holds, and the keyword
        arguments that rebuild the set (``GraspSet(**arrays)``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) is not None}

    def save(self, path) -> Path:
        """Write to ``.npz`` (every field, lossless) or GraspNet ``.npy`` ((N, 17) array; the
        support count is not part of that format and is lost)."""
        path = Path(path)
        if path.suffix == ".npz":
            np.savez(path, **self.arrays())
        elif path.suffix == ".npy":
            np.save(path, self.to_graspnet_array())
        else:
            raise ValueError(f"path: expected a .npz or .npy file, got {path.name!r}")
        return path

    @classmethod
    def load(cls, path) -> GraspSet:
        """Read a file written by ``save`` (``.npz``) or a GraspNet ``.npy`` array."""
        path = Path(path)
        if path.suffix == ".npz":
            with np.load(path) as data:
                known = {f.name for f in fields(cls)}
                unknown = sorted(set(data.files) - known)
                if unknown:
                    raise ValueError(f"path: {path.name!r} holds arrays {unknown} that are not "
                                     f"GraspSet fields {sorted(known)}")
                missing = [k for k in ("quaternions", "positions", "scores") if k not in data.files]
                if missing:
                    raise ValueError(f"path: {path.name!r} lacks the arrays {missing}")
                return cls(**{k: data[k] for k in data.files})
        if path.suffix == ".npy":
            return cls.from_graspnet_array(np.load(path))
        raise ValueError(f"path: expected a .npz or .npy file, got {path.name!r}")

    def __repr__(self) -> str:
        extra = [n for n in _OPTIONAL if getattr(self, n) is not None]
        score = (f", scores in [{self.scores.min():.3g}, {self.scores.max():.3g}]"
                 if len(self) else "")
        return f"GraspSet(n={len(self)}{score}{', with ' + ', '.join(extra) if extra else ''})"
