"""Settings of the antipodal detector: one frozen group per stage, in data-flow order.

``AntipodalConfig`` nests ten groups, each read mainly by one module of the detector:

=================  ==================================================  =================
group              what it sets                                        read by
=================  ==================================================  =================
``surface``        cleaning, downsampling, normals and their           ``surface``,
                   reliability                                         ``proposals``
``candidates``     seeds and the gripper frames proposed at them       ``proposals``
``contacts``       opening from the observed extent, contact angles    ``contacts``
``scoring``        friction limits and the score                       ``scoring``
``hidden_walls``   single views: is an unseen contact wall supported   ``hidden_walls``
``wall_prior``     single views: a learned prior for candidates with   ``wall_prior``
                   an unseen contact wall that the tests above drop
``visibility``     single views: fingers and probes against the        ``visibility``
                   occlusion z-buffer
``collision``      finger, palm and corridor boxes against the points  ``antipodal``
``suppression``    non-maximum suppression and top-k                   ``antipodal``
``compute``        torch dtype, device and threads                     ``antipodal``
=================  ==================================================  =================

A setting is given in its group, ``AntipodalConfig(scoring=ScoringConfig(friction_max=1.0))``,
and read from it, ``config.scoring.friction_max``; field names are unique across the groups.

The defaults were chosen on the single views of benchmarks/detector.py (240x180 px, about
2 mm between points), which measures what they reach; what each was measured against is
listed in docs/perception.md ("Detector settings and what they were measured against").
"""

from __future__ import annotations

from dataclasses import dataclass


def _check_at_least(group, names: tuple[str, ...], low: float) -> None:
    for name in names:
        if getattr(group, name) < low:
            raise ValueError(f"{name}: must be >= {low:g}, got {getattr(group, name)}")


def _check_within(group, names: tuple[str, ...], low: float, high: float) -> None:
    for name in names:
        if not low <= getattr(group, name) <= high:
            raise ValueError(f"{name}: must be in [{low:g}, {high:g}], got "
                             f"{getattr(group, name)}")


@dataclass(frozen=True)
class SurfaceConfig:
    """The downsampled cloud and its PCA normals (``surface``)."""

    min_points: int = 30
    """Clouds with fewer finite points, or fewer after downsampling, give an empty GraspSet."""
    voxel_size: float = 0.004
    """Voxel edge of the downsampled cloud used for everything after cleaning, metres."""
    normal_radius: int = 2
    """Radius of the PCA normals' neighbourhood, in voxels."""
    sparse_spacing: float = 0.0
    """If > 0: clouds from a depth image whose neighbouring points lie farther apart than
    this at their median depth (``grid_pitch``), metres, get ``normal_radius + 1``. Off (0):
    measured with 0.0025 against off on 160x120 and 96x72 images, it raises precision on
    convex hulls and cylinders but loses most sphere grasps; 240x180 images are unchanged."""
    normal_orientation: str = "camera"
    """'camera': normals towards the camera (single views); 'centroid': away from the
    cloud's centroid (complete clouds of one convex-ish object)."""
    max_curvature: float = 0.02
    """Points with a larger surface variation (edges, corners) have blended normals: they
    give no seeds and do not count as observed contact walls. Measured against 0.03: higher
    precision on convex hulls and boxes."""
    min_planarity: float = 0.2
    """Points whose neighbourhood's second variance is below this fraction of the first (a
    line of points, e.g. the one or two scan lines a grazing wall gets) fix no normal: their
    PCA normal is arbitrary about the line, yet their surface variation is ~0, so without
    this test they would pass as walls and decide contact angles."""

    def __post_init__(self):
        _check_at_least(self, ("normal_radius", "min_points"), 1)
        _check_at_least(self, ("sparse_spacing",), 0)
        if self.normal_orientation not in ("camera", "centroid"):
            raise ValueError("normal_orientation: expected 'camera' or 'centroid', got "
                             f"{self.normal_orientation!r}")
        _check_within(self, ("min_planarity",), 0, 1)


@dataclass(frozen=True)
class CandidateConfig:
    """Seeds and the candidate gripper frames proposed at them (``proposals``)."""

    n_seeds: int = 64
    """Seed points per call (farthest-point sampling over the downsampled RoI)."""
    support_plane_fraction: float = 0.3
    """A plane holding at least this fraction of the RoI points (the table) gives no seeds
    (it stays an obstacle); 1 disables the test."""
    single_view: bool = True
    """Propose single-view candidates (approach along the inward normal)."""
    n_rotations: int = 6
    """Single-view closing-axis angles per seed over [0, 180) degrees (30 degree steps)."""
    pair: bool = True
    """Propose pair candidates (needs both contact sides observed: full clouds, meshes)."""
    pair_friction: float = 0.5
    """Friction cone used to find pair partners."""
    n_approaches: int = 8
    """Pair-mode approach directions per contact pair over 360 degrees."""
    depths: tuple[float, ...] = (0.01, 0.02, 0.03)
    """Finger reach past the grasp point, metres (GraspNet samples 0.01 to 0.04)."""
    neighbourhood: int = 384
    """Points around each seed (or contact pair) whose extent and normals a candidate is
    judged on; the final grasps are collision-checked against every observed point."""

    def __post_init__(self):
        _check_at_least(self, ("n_seeds", "neighbourhood", "n_rotations", "n_approaches"), 1)
        if not self.depths or any(d <= 0 for d in self.depths):
            raise ValueError(f"depths: need positive depths, got {self.depths}")
        if not (self.single_view or self.pair):
            raise ValueError("single_view, pair: enable at least one candidate mode")


@dataclass(frozen=True)
class ContactConfig:
    """The opening and the contact angle on each side of a candidate (``contacts``)."""

    clearance: float = 0.0065
    """Opening added on each side of the observed extent, metres."""
    min_inner_points: int = 8
    """Downsampled points needed between the jaws."""
    wall_angle_deg: float = 20.0
    """A normal within this angle of the approach axis faces the gripper and is not a contact
    wall: a side with only such points at its extreme is treated as unseen (hidden)."""
    extreme_tol: float = 0.002
    """Points within this of the extreme along the closing axis count as the contact, m
    (half the voxel: the points of the extreme's own layer)."""
    contact_normal: str = "extreme"
    """Which normal of a seen contact wall gives its contact angle: 'extreme', that of the
    wall point farthest out along the closing axis (the finger touches there first; on a
    polyhedron the best-aligned normal near the extreme is often a neighbouring face that
    the finger does not reach); 'aligned', the best-aligned wall normal within
    ``extreme_tol`` of the extreme (optimistic; what mesh annotation uses, whose normals
    are exact). Measured against 'aligned' on random convex hulls: higher precision, fewer
    grasps."""
    single_quarter_slope: float = 1.0
    """Assumed outline slope of an unseen wall seen in only one quarter of the finger height
    (a corner or a thin edge: the contact's orientation is unknown, so mu = 1)."""

    def __post_init__(self):
        if self.contact_normal not in ("extreme", "aligned"):
            raise ValueError("contact_normal: expected 'extreme' or 'aligned', got "
                             f"{self.contact_normal!r}")


@dataclass(frozen=True)
class ScoringConfig:
    """Friction limits and the score of a candidate (``scoring``)."""

    friction_max: float = 0.4
    """Candidates needing a larger friction coefficient are dropped. GraspNet grades mu up
    to 1.0; 0.4 is the friction the benchmark's ground truth assumes (the contact angles of
    single views are estimates: a tighter limit trades recall for precision)."""
    hidden_friction_max: float = 0.3
    """``friction_max`` for candidates with an unseen contact wall, whose angle is only read
    from the outline (a coarser estimate: a margin under 0.4). Measured against 0.4: higher
    precision on convex hulls and boxes, fewer cylinder grasps."""
    hidden_penalty: float = 0.9
    """Score factor per contact side whose wall was not observed."""

    def __post_init__(self):
        _check_at_least(self, ("friction_max", "hidden_friction_max"), 0)


@dataclass(frozen=True)
class HiddenWallConfig:
    """Single views: whether what is seen supports the assumed direction of an unseen contact
    wall, along the approach axis (``hidden_walls``; with ``visibility.occlusion_check``)."""

    hidden_view_max: float = 0.45
    """A candidate with an unseen contact wall is dropped when its closing axis is more
    aligned with the camera ray than this (|cos|): that wall then faces away from the
    camera, the object's shadow behind it is deep and the assumed wall is a guess;
    near-grazing closing axes leave a thin shadow. Measured on random convex hulls against
    the precision of such grasps per |cos|; 1 disables the test. Prismatic candidates are
    held to ``prismatic_view_max``."""
    hidden_oblique_max: float = 0.02
    """A candidate with an unseen contact wall is dropped when more than this fraction of
    the reliable normals among its ``neighbourhood`` points are oblique in its closing plane
    (``oblique_fraction``, ``oblique_range_deg``). The assumed wall holds on prismatic
    surfaces (boxes; cylinders from above or along their axis), whose visible faces are
    parallel or perpendicular to the approach, and is a guess where the visible faces around
    are tilted (polyhedra), whose face hidden behind the silhouette may widen or narrow.
    Measured on the single views of benchmarks/detector.py against the precision of such
    grasps on convex hulls and boxes; 1 disables the test."""
    oblique_range_deg: tuple[float, float] = (25.0, 65.0)
    """Tilts of a normal from the approach axis, in the closing plane, that count as oblique,
    degrees: away from faces that face the gripper (0) and walls along the approach (90),
    with a margin for PCA noise and rounded edges."""
    silhouette_turn_deg: float = 45.0
    """Exception to ``hidden_oblique_max``: kept where, on every unseen side, a reliable normal
    within two ``extreme_tol`` of the observed extreme is tilted more than this from the
    approach axis and none at the extreme faces the gripper: the visible surface turns
    towards the approach there, a smooth silhouette (a cylinder's side, a sphere) whose
    hidden rest continues the turn, not a crease into an unknown face. 90 disables it."""
    silhouette_view_max: float = 0.2
    """... and only where the closing axis is within this |cos| of square to the camera ray:
    the shadow behind a silhouette, where the surface may still widen, opens with it."""
    prismatic_view_max: float = 1.0
    """``hidden_view_max`` for prismatic candidates: one unseen wall, at most
    ``prismatic_oblique_max`` oblique normals around and a seen wall within
    ``prismatic_seen_angle_deg`` of square to the closing axis (a box's opposite faces):
    there the assumed wall is supported by what is seen, so a deep shadow is no reason to
    drop it. Measured against 0.45 on boxes: more grasps per view at the same precision."""
    prismatic_oblique_max: float = 0.02
    """Largest oblique fraction (``oblique_fraction``) of a prismatic candidate."""
    prismatic_seen_angle_deg: float = 10.0
    """Largest angle between a prismatic candidate's seen contact normal and its closing
    axis, degrees."""

    def __post_init__(self):
        _check_within(self, ("hidden_view_max", "hidden_oblique_max", "silhouette_view_max",
                             "prismatic_view_max", "prismatic_oblique_max"), 0, 1)
        _check_within(self, ("silhouette_turn_deg", "prismatic_seen_angle_deg"), 0, 90)
        lo, hi = self.oblique_range_deg
        if not 0 <= lo < hi <= 90:
            raise ValueError(f"oblique_range_deg: expected 0 <= low < high <= 90, got "
                             f"{self.oblique_range_deg}")


@dataclass(frozen=True)
class WallPriorConfig:
    """Single views: a learned prior (``wall_prior``) for the candidates with an unseen contact
    wall that ``hidden_walls`` or ``hidden_friction_max`` drop. With ``learned``, such a
    candidate needing at most ``prior_friction_max`` is kept where the prior gives it a
    probability of being a good grasp of at least ``prior_threshold``, its score multiplied by
    that probability; the others are unchanged. Off by default."""

    learned: bool = False
    """Apply the prior (with ``visibility.occlusion_check``, as the tests it overrides)."""
    prior_threshold: float = 0.5
    """Smallest probability of a good grasp a dropped candidate needs to be kept."""
    prior_friction_max: float = 0.6
    """Largest friction coefficient a candidate with an unseen wall may need to be given to
    the prior (``hidden_friction_max`` still applies without it)."""
    prior_weights: str = ""
    """File of the prior's weights (``wall_prior_training``); "": the shipped weights."""

    def __post_init__(self):
        _check_within(self, ("prior_threshold",), 0, 1)
        _check_at_least(self, ("prior_friction_max",), 0)


@dataclass(frozen=True)
class VisibilityConfig:
    """Single views: the fingers, the palm and probes beyond the contacts against the space
    hidden behind the observed surface (``visibility``)."""

    occlusion_check: bool = True
    """Reject grasps whose fingers lie in space hidden behind the observed surface, and
    apply the ``hidden_walls`` tests (single views; off for complete clouds, which have no
    single camera)."""
    occlusion_tol: float = 0.01
    """Depth behind the observed surface a finger sample may lie at, metres."""
    occlusion_cell: float = 0.002
    """Cell size of the occlusion z-buffer at the cloud's median depth, metres (finer cells
    keep space just beside a silhouette free; empty cells count as free)."""
    occlusion_pixels: float = 1.0
    """... but at least this many pixels of the depth image the cloud came from, when its
    points lie on a pixel grid as seen from ``camera_pose`` (``grid_pitch``): cells finer
    than the pixels leave holes in the z-buffer, which count as free. Measured against 0 and
    1.5 on 96x72 and 240x180 images; 0 disables it."""
    probe_offset: float = 0.002
    """Both contact walls observed: space this far beyond each observed extreme (at half and
    full finger depth) must not hide behind the surface, metres; if it does, the object may
    widen there, out of sight, and the true contact lies elsewhere."""
    probe_tol: float = 0.003
    """Depth behind the observed surface a probe may lie at, metres."""

    def __post_init__(self):
        _check_at_least(self, ("occlusion_pixels", "probe_offset", "probe_tol"), 0)


@dataclass(frozen=True)
class CollisionConfig:
    """The final grasps' fingers, palm and approach corridor against every observed point."""

    corridor: float = 0.05
    """Approach distance behind the palm checked for collisions, metres (GraspNet: 5 cm)."""
    scene_margin: float = 0.06
    """Scene points farther than this from the RoI's bounding box are ignored, metres."""


@dataclass(frozen=True)
class SuppressionConfig:
    """Non-maximum suppression and the number of grasps returned (``suppression``)."""

    nms_distance: float = 0.01
    """Grasps closer than this (metres) ..."""
    nms_angle_deg: float = 30.0
    """... and within this rotation angle (half-turn symmetric) of a better one are dropped."""
    top_k: int = 50
    """Grasps returned, best first."""

    def __post_init__(self):
        _check_at_least(self, ("top_k",), 1)


@dataclass(frozen=True)
class ComputeConfig:
    """Where and how the torch computation runs."""

    dtype: str = "float32"
    """Torch dtype of the computation ('float32' or 'float64')."""
    device: str = "cpu"
    """Torch device."""
    num_threads: int | None = 1
    """Torch CPU threads while detecting (restored after): the tensors are small, a second
    thread gains ~10 %, and on a busy CPU OpenMP threads slow the call down up to 4x
    (measured with two competing processes on two cores); None leaves torch's setting."""

    def __post_init__(self):
        if self.num_threads is not None and self.num_threads < 1:
            raise ValueError(f"num_threads: must be >= 1 or None, got {self.num_threads}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype: expected 'float32' or 'float64', got {self.dtype!r}")


#: Group name -> its class, in data-flow order.
GROUPS: dict[str, type] = {
    "surface": SurfaceConfig, "candidates": CandidateConfig, "contacts": ContactConfig,
    "scoring": ScoringConfig, "hidden_walls": HiddenWallConfig,
    "wall_prior": WallPriorConfig, "visibility": VisibilityConfig, "collision": CollisionConfig,
    "suppression": SuppressionConfig, "compute": ComputeConfig,
}
@dataclass(frozen=True)
class AntipodalConfig:
    """Settings of ``AntipodalDetector`` (single views; ``FULL_CLOUD`` for complete clouds),
    one group per stage (defaults: each group's defaults).

    Raises:
        ValueError for a group of the wrong type, naming it; each group checks its own values.
    """

    surface: SurfaceConfig = SurfaceConfig()
    candidates: CandidateConfig = CandidateConfig()
    contacts: ContactConfig = ContactConfig()
    scoring: ScoringConfig = ScoringConfig()
    hidden_walls: HiddenWallConfig = HiddenWallConfig()
    wall_prior: WallPriorConfig = WallPriorConfig()
    visibility: VisibilityConfig = VisibilityConfig()
    collision: CollisionConfig = CollisionConfig()
    suppression: SuppressionConfig = SuppressionConfig()
    compute: ComputeConfig = ComputeConfig()

    def __post_init__(self):
        for name, cls in GROUPS.items():
            group = getattr(self, name)
            if not isinstance(group, cls):
                raise ValueError(f"{name}: expected a {cls.__name__}, got "
                                 f"{type(group).__name__}")


#: Full clouds (fused views, mesh samples): normals away from the centroid, no occlusion
#: check (there is no single camera).
FULL_CLOUD = AntipodalConfig(surface=SurfaceConfig(normal_orientation="centroid"),
                             visibility=VisibilityConfig(occlusion_check=False))

#: Single views with the learned prior for unseen contact walls (``wall_prior``, the shipped
#: weights); ``gamma eval --detector antipodal-prior``.
WITH_WALL_PRIOR = AntipodalConfig(wall_prior=WallPriorConfig(learned=True))
