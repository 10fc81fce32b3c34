"""The one seed derivation: its values (pinned: records and training runs depend on them),
its distinctness and its refusals."""

import numpy as np
import pytest

from gamma.seeding import SEED_STRIDE, derive_seed, stream, stream_seed


def test_derive_seed_is_the_stride_rule_and_never_collides_below_the_stride():
    assert derive_seed(0, 0) == 0 and derive_seed(3, 7) == 3 * 1_000_003 + 7
    seeds = {derive_seed(s, i) for s in range(4) for i in (0, 1, 999, SEED_STRIDE - 1)}
    assert len(seeds) == 16
    with pytest.raises(ValueError, match="non-negative"):
        derive_seed(-1, 0)
    with pytest.raises(ValueError, match="non-negative"):
        derive_seed(0, -5)


def test_streams_are_numpys_seed_sequence_of_the_keys():
    want = np.random.SeedSequence([5, 2, 9]).generate_state(1)[0]
    assert stream_seed(5, 2, 9) == int(want)
    a, b = stream(5, 2).random(4), np.random.default_rng(np.random.SeedSequence([5, 2]))
    np.testing.assert_array_equal(a, b.random(4))
    # neighbouring keys give other streams, the same keys the same stream
    assert stream_seed(5, 2, 9) != stream_seed(5, 2, 10) != stream_seed(5, 3, 9)
    np.testing.assert_array_equal(stream(1, 1).random(3), stream(1, 1).random(3))


def test_the_evaluation_and_training_streams_come_from_it():
    # the places that seed streams use these functions, not formulas of their own
    import inspect

    import gamma.eval.runner as runner
    import gamma.rl.env as env
    import gamma.rl.train as train
    import gamma.sim.vector as vector

    for module in (runner, env, train, vector):
        src = inspect.getsource(module)
        assert "1_000_003" not in src and "SeedSequence(" not in src, module.__name__
