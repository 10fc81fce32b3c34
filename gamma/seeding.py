"""How every random stream of a run is seeded from the run's one ``seed``.

- ``derive_seed(seed, index)``: the integer seed of the run's ``index``-th stream of a kind
  (an evaluation episode, a training update's episode restart, a block of environments):
  ``seed * 1_000_003 + index``, distinct for every (seed, index) with index < 1,000,003.
- ``stream_seed(seed, *keys)`` / ``stream(seed, *keys)``: the seed / numpy Generator of a
  stream named by several keys (an environment's episode draws, one episode's detector noise),
  through numpy's SeedSequence, which hashes the keys so that neighbouring keys give
  unrelated streams.

Inside the graspability pipeline, environment e of a pipeline seeded s samples its state
rows from ``s + e`` (gamma.encoding.GraspStateEncoder).
"""

from __future__ import annotations

import numpy as np

#: The multiplier of ``derive_seed``: a prime above any index used (episodes, updates).
SEED_STRIDE = 1_000_003


def derive_seed(seed: int, index: int) -> int:
    """``seed * SEED_STRIDE + index``: the seed of stream ``index`` of a run seeded ``seed``."""
    if seed < 0 or index < 0:
        raise ValueError(f"derive_seed: expected non-negative seed and index, got {seed}, "
                         f"{index}")
    return int(seed) * SEED_STRIDE + int(index)


def stream_seed(seed: int, *keys: int) -> int:
    """A 32-bit seed of the stream ``(seed, *keys)`` (numpy SeedSequence's first word)."""
    return int(np.random.SeedSequence([int(seed), *map(int, keys)]).generate_state(1)[0])


def stream(seed: int, *keys: int) -> np.random.Generator:
    """The numpy Generator of the stream ``(seed, *keys)``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, keys)]))


__all__ = ["SEED_STRIDE", "derive_seed", "stream", "stream_seed"]
