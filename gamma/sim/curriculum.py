"""A training aid: episodes whose robot starts nearer the target early in training.

Importable without numpy (training presets name it); its ``start`` loads the scene generator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:
    from gamma.sim.scenes.types import Episode


@dataclass(frozen=True)
class StartCurriculum:
    """Training episodes whose robot starts nearer the target at first (a training aid, not
    a change of the task: evaluation episodes keep the benchmark's start distances).

    The start distance range widens linearly with the environment steps taken (all
    environments together) from ``near`` to the benchmark's ``FAR`` (1-2.5 m) over
    ``steps``; from then on every episode keeps the start it was drawn with.
    Nearer starts are redrawn in the episode's own scene (gamma.sim.scenes.generator
    .resample_start), so a solvable episode stays solvable; an episode with no clear pose
    in the range keeps its drawn start (Fetch, whose footprint with the arm at home has a
    0.72 m radius, at 0.8-1.2 m: 57 of its first 200 non-cluttered training episodes).

    Attributes:
        near: (min, max) start distance at step 0, m (the benchmark's is 1-2.5 m).
        steps: environment steps over which the range widens to the benchmark's.
    """

    near: tuple[float, float] = (0.8, 1.2)
    steps: int = 4_000_000
    #: The benchmark's range, m (gamma.sim.scenes.generator.SceneConfig().start_distance).
    FAR: ClassVar[tuple[float, float]] = (1.0, 2.5)

    def __post_init__(self):
        lo, hi = self.near
        if not 0 < lo <= hi:
            raise ValueError(f"StartCurriculum.near: expected 0 < min <= max, got {self.near}")
        if self.steps < 1:
            raise ValueError(f"StartCurriculum.steps: must be >= 1, got {self.steps}")

    def distance_range(self, env_steps: int) -> tuple[float, float] | None:
        """The (min, max) start distance (m) of episodes begun after ``env_steps`` steps, or
        None once it is the benchmark's (episodes keep their drawn start)."""
        frac = env_steps / self.steps
        if frac >= 1:
            return None
        return tuple(float(a + frac * (b - a)) for a, b in zip(self.near, self.FAR))

    def start(self, episode: Episode, rng, env_steps: int) -> Episode:
        """``episode`` with its start redrawn from ``rng`` for ``distance_range(env_steps)``
        (unchanged from then on, or where no clear pose that near exists)."""
        from gamma.sim.episodes import scene_config
        from gamma.sim.robots import get_robot
        from gamma.sim.scenes.generator import resample_start

        span = self.distance_range(env_steps)
        if span is None:
            return episode
        moved = resample_start(episode, rng, span, get_robot(episode.robot).base_radius,
                               scene_config(episode.robot))
        return episode if moved is None else moved


__all__ = ["StartCurriculum"]
