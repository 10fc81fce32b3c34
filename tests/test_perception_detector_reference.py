"""The built-in detector against recorded outputs on fixed synthetic views, and its settings'
groups."""

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest
from test_perception_detector import _full_cloud, _single_view  # the same views as there

from gamma.perception import render, shapes
from gamma.perception.detector import (
    FULL_CLOUD,
    AntipodalConfig,
    AntipodalDetector,
    CandidateConfig,
    ComputeConfig,
    ScoringConfig,
    SurfaceConfig,
)
from gamma.perception.detector.config import GROUPS

#: Grasps and per-grasp diagnostics the detector returned on the views of ``_views``,
#: keyed "<view>/<array>" (positions, rotations, scores, widths, depths, mu, hidden, pair).
REFERENCE = Path(__file__).parent / "data" / "detector_reference.npz"


def _views():
    """(name, detector, points, camera pose, scene points, tolerance): a sphere seen once at
    the defaults (float32), a box seen once in float64 and a convex hull's full cloud."""
    roi, rest, pose = _single_view(shapes.random_shape("sphere", 14), 55, 300)
    # float32 outputs: recorded on an AVX-512 CPU, they differ by up to 3.2e-6 (mu; scores
    # 1.3e-6) on an AVX2 one, whose kernels round otherwise; 2e-5 is ~300 float32 ulps of 1.
    yield "sphere_single", AntipodalDetector(), roi, pose, rest, 2e-5
    roi, rest, pose = _single_view(shapes.random_shape("box", 12), 60, 200)
    f64 = AntipodalConfig(compute=ComputeConfig(dtype="float64"))
    yield "box_single_float64", AntipodalDetector(f64), roi, pose, rest, 1e-9
    yield ("convex_full", AntipodalDetector(FULL_CLOUD), _full_cloud(shapes.random_shape(
        "convex", 16)), render.look_at([0.3, 0.2, 0.35], [0, 0, 0.03]), None, 2e-5)


def test_grasps_match_the_recorded_reference():
    ref = np.load(REFERENCE)
    for name, det, pts, pose, scene, tol in _views():
        g = det.detect(pts, pose, scene_points=scene)
        info = det.last_info
        assert len(g) == len(ref[f"{name}/scores"]) > 0, name
        for key, got in (("positions", g.positions), ("rotations", g.rotations),
                         ("scores", g.scores), ("widths", g.widths), ("depths", g.depths),
                         ("mu", info.mu)):
            np.testing.assert_allclose(got, ref[f"{name}/{key}"], rtol=0, atol=tol,
                                       err_msg=f"{name}/{key}")
        np.testing.assert_array_equal(info.hidden, ref[f"{name}/hidden"], err_msg=name)
        np.testing.assert_array_equal(info.pair, ref[f"{name}/pair"], err_msg=name)


def test_settings_are_given_and_read_in_their_groups():
    # field names are unique across the groups, and no group is named like a field
    names = [f.name for c in GROUPS.values() for f in dataclasses.fields(c)]
    assert len(names) == len(set(names)) and not set(names) & set(GROUPS)
    cfg = AntipodalConfig(scoring=ScoringConfig(friction_max=0.3),
                          candidates=CandidateConfig(depths=(0.02,)),
                          surface=SurfaceConfig(normal_orientation="centroid"))
    assert cfg.scoring.friction_max == 0.3 and cfg.scoring.hidden_penalty == \
        ScoringConfig().hidden_penalty and cfg.contacts == AntipodalConfig().contacts
    single = dataclasses.replace(FULL_CLOUD, candidates=CandidateConfig(pair=False))
    assert not single.candidates.pair and single.surface == FULL_CLOUD.surface
    assert pickle.loads(pickle.dumps(cfg)) == cfg and hash(cfg) == hash(dataclasses.replace(cfg))
    with pytest.raises(TypeError, match="friction_max"):  # a setting outside its group
        AntipodalConfig(friction_max=0.3)
    with pytest.raises(ValueError, match="scoring: expected a ScoringConfig"):
        AntipodalConfig(scoring=CandidateConfig())
    with pytest.raises(ValueError, match="friction_max"):  # each group checks its values
        ScoringConfig(friction_max=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.scoring = ScoringConfig()
