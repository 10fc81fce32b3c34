"""The built-in antipodal grasp detector: geometric, vectorized on torch, no learned weights.

Stands in for GSNet (Sec. IV-A, Eq. (2)) where its weights are not available. Modules, in
the order the data flows through ``AntipodalDetector.detect``:

1. ``surface``: drop non-finite points (counted), voxel-downsample, PCA normals over
   voxel-hashed neighbourhoods, oriented towards the camera (with several views, a camera
   that observed the point); edges (blended normals) and
   lines of points (no normal) are unreliable: neither seeds nor contact walls;
2. ``proposals``: seeds by farthest-point sampling, off the dominant plane (the table);
   single-view candidates (approach along the inward normal, closing axes turned about it)
   and pair candidates (an opposing point inside the friction cone, approaches all around
   the closing axis), at a few depths;
3. ``contacts``: the opening from the *observed* extent of the points between the fingers,
   re-centred, plus a clearance; the contact angle on each side from the outermost wall
   normal at the extreme, or, where the side is not seen, from the outline of a wall
   assumed along the approach axis;
4. ``scoring``: mu = tan(the larger contact angle), the smallest friction coefficient that
   holds the grasp (GraspNet-1Billion's convention); candidates needing more than
   ``friction_max`` are dropped; score = min(1, 1.1 - mu) times ``hidden_penalty`` per
   unseen side;
5. ``hidden_walls`` (single views; with several, the last view's camera): unseen contact
   walls whose assumed direction what is seen does not support are dropped; with
   ``wall_prior.learned``, ``wall_prior``'s small PointNet, trained on generated shapes,
   keeps those of them (up to ``prior_friction_max``) it judges likely good;
6. ``visibility`` and ``gamma.perception.collision``: fingers, palm and probes beyond seen
   contacts must not lie in space hidden behind the observed surface (behind it in every
   view, when ``detect_views`` is given several); fingers, palm and approach corridor must
   not hit any observed point (RoI and scene);
7. ``suppression``: non-maximum suppression, top-k.

``config`` holds the settings, one group per stage; ``antipodal`` the detector. Measured in
benchmarks/detector.py (quality against the true meshes, speed on one core).
"""

from gamma.perception.detector.antipodal import AntipodalDetector, DetectionInfo
from gamma.perception.detector.config import (
    FULL_CLOUD,
    WITH_WALL_PRIOR,
    AntipodalConfig,
    CandidateConfig,
    CollisionConfig,
    ComputeConfig,
    ContactConfig,
    HiddenWallConfig,
    ScoringConfig,
    SuppressionConfig,
    SurfaceConfig,
    VisibilityConfig,
    WallPriorConfig,
)
from gamma.perception.detector.contacts import evaluate_groups
from gamma.perception.detector.hidden_walls import (
    contact_sides,
    deep_unseen_wall,
    oblique_fraction,
    unsupported_hidden_walls,
)
from gamma.perception.detector.proposals import (
    CandidateGroup,
    dominant_plane,
    propose,
    select_seeds,
)
from gamma.perception.detector.scoring import antipodal_scores, friction_ok
from gamma.perception.detector.suppression import nms, similar
from gamma.perception.detector.surface import grid_pitch, normal_radius, surface_normals
from gamma.perception.detector.visibility import (
    fingers_visible,
    observing_cameras,
    occlusion_grid,
)

__all__ = [
    "FULL_CLOUD",
    "WITH_WALL_PRIOR",
    "AntipodalConfig",
    "AntipodalDetector",
    "CandidateConfig",
    "CandidateGroup",
    "CollisionConfig",
    "ComputeConfig",
    "ContactConfig",
    "DetectionInfo",
    "HiddenWallConfig",
    "ScoringConfig",
    "SuppressionConfig",
    "SurfaceConfig",
    "VisibilityConfig",
    "WallPriorConfig",
    "antipodal_scores",
    "contact_sides",
    "deep_unseen_wall",
    "dominant_plane",
    "evaluate_groups",
    "fingers_visible",
    "friction_ok",
    "grid_pitch",
    "nms",
    "normal_radius",
    "oblique_fraction",
    "observing_cameras",
    "occlusion_grid",
    "propose",
    "select_seeds",
    "similar",
    "surface_normals",
    "unsupported_hidden_walls",
]
