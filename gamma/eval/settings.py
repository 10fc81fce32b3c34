"""What every episode of one evaluation run shares (``EvalSettings``): plain values, so the
command line reads them without loading the simulator."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class EvalSettings:
    """What every episode of an evaluation run shares, whichever method, robot and set."""

    detector: Literal["oracle", "antipodal", "antipodal-prior", "cgn"] = "oracle"
    """Grasp detector of the pipeline: the noisy oracle (fast), the built-in detector, the
    built-in detector with its learned prior for unseen contact walls
    (``WITH_WALL_PRIOR``, shipped weights), or the learned Contact-GraspNet of
    cgn-pytorch (optional, gamma.perception.cgn; 3-4 s a call on one core)."""
    mode: Literal["kinematic", "physics"] = "kinematic"
    """Simulator mode; "physics" also measures LiftSR."""
    workers: int = 0
    """Worker processes (0: one per CPU core)."""
    seed: int = 0
    """Seed of the detector noise and the state sampling (plus the episode index)."""
    depth_size: tuple[int, int] = (64, 64)
    """Width and height of both cameras' depth images, the policies' images, pixels (64x64
    by default; about 5 mm between points at 0.3 m from the gripper camera). The built-in
    detector runs on its own denser image (``detector_image``)."""
    stochastic: bool = False
    """Learned methods sample their actions as in training instead of acting with the mean."""
    detector_image: Literal["auto", "policy", "perception"] = "auto"
    """The gripper image the detector runs on: "perception", the gripper camera at a real
    wrist camera's density (PickSim.perception_image at PickConfig.perception_size,
    rendered on detection steps only); "policy", the policy's own image (``depth_size``);
    "auto": "perception" for the built-in and learned detectors, "policy" for the oracle
    (its visibility radius is set for that image)."""

    detect_views: int = 1
    """The detector sees the views of the episode's last this many detection steps
    (``PipelineConfig.detect_views``; 1: the current view only)."""

    @property
    def perception_image(self) -> bool:
        """The detector runs on the perception image (``detector_image`` resolved)."""
        if self.detector_image == "auto":
            return self.detector != "oracle"
        return self.detector_image == "perception"

    def __post_init__(self):
        w, h = self.depth_size
        if w < 1 or h < 1:
            raise ValueError(f"depth_size: expected positive (width, height), got "
                             f"{self.depth_size}")
        if isinstance(self.detect_views, bool) or not isinstance(self.detect_views, int) \
                or self.detect_views < 1:
            raise ValueError(f"detect_views: expected an integer >= 1, got "
                             f"{self.detect_views!r}")


__all__ = ["EvalSettings"]
