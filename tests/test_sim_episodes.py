"""Evaluation sets: reproducible bit for bit, seeds disjoint from training."""

import pytest

from gamma.sim.episodes import (
    EVAL_KINDS,
    EVAL_SEED_BASE,
    EVAL_SET_DIGESTS,
    EVAL_SET_PREFIX_DIGESTS,
    EVAL_SET_SIZE,
    PREFIX_SIZE,
    TRAIN_SEED_LIMIT,
    eval_episode,
    eval_set_digest,
    eval_set_name,
    training_episode,
)


@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
@pytest.mark.parametrize("kind", EVAL_KINDS)
def test_eval_set_prefix_checksum(robot, kind):
    """Regenerating the first PREFIX_SIZE episodes reproduces the pinned digest."""
    assert eval_set_digest(robot, kind, PREFIX_SIZE) == EVAL_SET_PREFIX_DIGESTS[(robot, kind)]


@pytest.mark.slow
def test_full_eval_sets_checksum():
    """All 4 x 1,000 evaluation episodes regenerate bit for bit (about 40 s)."""
    for (robot, kind), digest in EVAL_SET_DIGESTS.items():
        assert eval_set_digest(robot, kind) == digest, (robot, kind)
    assert len(EVAL_SET_DIGESTS) == 4


def test_eval_seeds_are_disjoint_from_training():
    for base in EVAL_SEED_BASE.values():
        assert base >= TRAIN_SEED_LIMIT
    ranges = sorted((b, b + EVAL_SET_SIZE) for b in EVAL_SEED_BASE.values())
    assert ranges[0][1] <= ranges[1][0]
    with pytest.raises(ValueError, match="seed"):
        training_episode("b1z1", EVAL_SEED_BASE["cluttered"], True)
    ep = eval_episode("b1z1", "cluttered", 3)
    assert ep.seed == EVAL_SEED_BASE["cluttered"] + 3 and ep.cluttered
    with pytest.raises(ValueError, match="i"):
        eval_episode("b1z1", "cluttered", EVAL_SET_SIZE)
    with pytest.raises(ValueError, match="kind"):
        eval_episode("b1z1", "messy", 0)


def test_eval_set_name_names_the_digest():
    name = eval_set_name("b1z1", "noncluttered", 3)
    assert name.startswith("b1z1/noncluttered[0:3]@")
    assert name.endswith(eval_set_digest("b1z1", "noncluttered", 3)[:8])
