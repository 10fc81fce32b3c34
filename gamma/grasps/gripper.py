"""``GripperModel``: the geometry of a parallel-jaw gripper in the GraspNet convention.

Gripper frame (GraspNet-1Billion): x = approach (palm towards the object), y = closing (the
direction the fingers move), z = height. The origin is the *grasp point*: the fingers extend
``depth`` past it along +x, so the closing region between the fingers spans
``x in [depth - finger_depth, depth]``, ``|y| < width / 2``, ``|z| < finger_height / 2``. The
palm is a box behind the fingers, ``x in [depth - finger_depth - palm_depth, depth -
finger_depth]``, as wide as the opened fingers and as tall as a finger (GraspNet's model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GripperModel:
    """Dimensions of a parallel-jaw gripper, metres. Defaults: a Robotiq 2F-85-like hand.

    Attributes:
        max_width: largest opening between the finger pads (2F-85: 85 mm).
        min_width: smallest opening a grasp may ask for.
        finger_depth: length of a finger along the approach axis, from the palm face to the
            tip; a grasp's ``depth`` (how far the tips reach past the grasp point) must not
            exceed it.
        finger_width: thickness of a finger along the closing axis (GraspNet's
            ``finger_width``).
        finger_height: extent of a finger along the height axis (GraspNet's ``height``).
        palm_depth: thickness of the palm box along the approach axis.
    """

    max_width: float = 0.085
    min_width: float = 0.0
    finger_depth: float = 0.05
    finger_width: float = 0.01
    finger_height: float = 0.02
    palm_depth: float = 0.02

    def __post_init__(self):
        for name in ("max_width", "finger_depth", "finger_width", "finger_height",
                     "palm_depth"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: must be a positive finite length, got {value}")
        if not 0 <= self.min_width < self.max_width:
            raise ValueError(f"min_width: must be in [0, max_width={self.max_width}), "
                             f"got {self.min_width}")

    @property
    def finger_thickness(self) -> float:
        """Alias of ``finger_width`` (thickness along the closing axis), metres."""
        return self.finger_width

    def boxes(self, width: float, depth: float) -> tuple[np.ndarray, np.ndarray]:
        """The gripper's solid parts as axis-aligned boxes in the gripper frame.

        Args:
            width: opening between the finger pads, metres.
            depth: how far the finger tips reach past the grasp point, metres.

        Returns:
            lower: (3, 3) box minimum corners (rows: left finger, right finger, palm), metres.
            upper: (3, 3) box maximum corners, same rows.
        """
        if not np.isfinite(width) or width < 0:
            raise ValueError(f"width: must be a non-negative length, got {width}")
        if not np.isfinite(depth):
            raise ValueError(f"depth: must be finite, got {depth}")
        hw, fw, hh = width / 2.0, self.finger_width, self.finger_height / 2.0
        base = depth - self.finger_depth
        lower = np.array([[base, -hw - fw, -hh],
                          [base, hw, -hh],
                          [base - self.palm_depth, -hw - fw, -hh]])
        upper = np.array([[depth, -hw, hh],
                          [depth, hw + fw, hh],
                          [base, hw + fw, hh]])
        return lower, upper

    def outline(self, width: float, depth: float) -> np.ndarray:
        """The U-shaped outline of the gripper in its x-y plane, for drawing.

        Args:
            width: opening between the finger pads, metres.
            depth: finger tip reach past the grasp point, metres.

        Returns:
            (9, 3) closed polyline (first point repeated last) in the gripper frame, z = 0:
            left finger tip, down the left finger, across the back of the palm, up the right
            finger, and back along the inner edges.
        """
        lower, _ = self.boxes(width, depth)
        hw, fw = width / 2.0, self.finger_width
        back, base = lower[2, 0], lower[0, 0]
        pts = [(depth, -hw - fw), (back, -hw - fw), (back, hw + fw), (depth, hw + fw),
               (depth, hw), (base, hw), (base, -hw), (depth, -hw)]
        out = np.zeros((len(pts) + 1, 3))
        out[:-1, :2] = pts
        out[-1] = out[0]
        return out
