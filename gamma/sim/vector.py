"""A batched pick environment: E PickSims stepped together with (E, ...) arrays.

The environments are split over worker processes (default: one per CPU core); observations,
actions, rewards and episode statistics live in one shared-memory block, so a step moves no
arrays through pipes, only a one-word command. ``num_workers=0`` runs everything in the calling
process (deterministic and easy to debug; the results are the same).

Episodes reset automatically: when environment i ends (grasp call or step limit), ``step``
returns the ended episode's reward, flags and statistics at index i, and the *first observation
of the next episode* in ``obs[...][i]``. ``reset(mask=...)`` restarts only the masked
environments (partial reset). Environment i draws its training seeds from its own generator,
seeded by ``(seed, i)``, so results do not depend on the number of workers.

Workers start with the ``forkserver`` method (no fork of a process that may hold threads), so
a script that creates a BatchedPickEnv with workers needs the usual
``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import multiprocessing.connection
import os
import pickle
from dataclasses import dataclass, replace
from multiprocessing import shared_memory

import numpy as np

from gamma.seeding import stream
from gamma.sim.episodes import training_episode, training_seed_limit
from gamma.sim.robots import get_robot
from gamma.sim.tasks.grasps import mesh_annotation_source
from gamma.sim.tasks.pick import PickConfig, PickSim

#: Per-environment statistics returned by ``step`` (float64 arrays (E,); flags are 0/1;
#: ``lift_success`` and ``contact_force`` (the step's largest robot-scene normal force sum, N,
#: PickSim's ``info["contact_force"]``) are NaN in kinematic mode, which has no forces).
INFO_KEYS = ("steps", "collisions", "path_length", "gaze_success", "grasp_success",
             "lift_success", "grasps_available", "grasp_called", "collided", "seed",
             "contact_force")
_NAN_WHEN_MISSING = ("lift_success", "grasps_available", "contact_force")


class WorkerExtension:
    """What a BatchedPickEnv runs inside its workers beside the simulators (an interface).

    ``fields``: name -> (per-environment shape, dtype) of extra shared arrays. ``start(lo, hi,
    sims, views, seed)`` is called once in each worker with its environments [lo, hi), their
    PickSims and the shared arrays (all E rows), and returns an object with
    ``after_reset(js, obs)`` (the environments lo + js, a list of local indices, began
    episodes; ``obs`` the list of their first observations) and ``after_step(js, obs, infos,
    dones)`` (every environment of the worker stepped, js = 0 .. hi - lo - 1; ``obs`` are the
    step's observations, an ended episode's last one where ``dones`` is True, before the
    automatic reset, which follows as one ``after_reset`` of the ended environments), and
    optionally ``before_step(actions) -> actions`` (turns the batch's actions (hi - lo,
    ``action_dim``) of the worker's environments into their PickSims' actions, e.g. an arm
    controller's) and ``get_state() -> picklable`` / ``set_state(state)`` (what it keeps
    between steps, for ``BatchedPickEnv.get_state``). The reset and step
    hooks see all of the worker's environments at once, so that per-step work can be batched.
    It must be picklable.
    """

    fields: dict = {}  # noqa: RUF012 (an interface's documented attribute)
    action_dim: int | None = None
    """Width of the batch's actions when ``before_step`` converts them; None: PickSim's."""

    def start(self, lo, hi, sims, views, seed):  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class _Layout:
    fields: dict  # name -> (shape, dtype, offset)
    nbytes: int


def _layout(num_envs: int, robot_name: str, config: PickConfig, extra=None,
            action_dim: int | None = None) -> _Layout:
    r = get_robot(robot_name)
    h, w = config.depth.height, config.depth.width
    a = action_dim or 3 + r.n_arm + 1
    spec = {
        "head_depth": ((h, w), np.float32), "gripper_depth": ((h, w), np.float32),
        "head_intrinsics": ((3, 3), np.float32), "gripper_intrinsics": ((3, 3), np.float32),
        "head_camera_pose": ((4, 4), np.float32), "gripper_camera_pose": ((4, 4), np.float32),
        "arm_joints": ((r.n_arm,), np.float32), "base_pose": ((3,), np.float32),
        "goal_world": ((3,), np.float32), "step": ((1,), np.int32),
        "goal_base": ((3,), np.float32),
        "goal_gripper": ((3,), np.float32), "gripper_pose": ((4, 4), np.float32),
        "_action": ((a,), np.float32), "_reward": ((), np.float64),
        "_terminated": ((), np.bool_), "_truncated": ((), np.bool_), "_reset": ((), np.bool_),
        "_reseed": ((), np.int64),
        **{f"_info_{k}": ((), np.float64) for k in INFO_KEYS},
        **(extra or {}),
    }
    fields, off = {}, 0
    for name, (shape, dtype) in spec.items():
        full = (num_envs, *shape)
        fields[name] = (full, np.dtype(dtype), off)
        off += int(np.prod(full)) * np.dtype(dtype).itemsize
        off = (off + 63) // 64 * 64
    return _Layout(fields, off)


def _views(buf, layout: _Layout) -> dict:
    return {k: np.ndarray(shape, dtype, buffer=buf, offset=off)
            for k, (shape, dtype, off) in layout.fields.items()}


class _Worker:
    """The environments [lo, hi) and their writers into the shared arrays."""

    def __init__(self, lo, hi, robot_name, cluttered, config, seed, grasp_source, views,
                 extension, curriculum, num_envs, seed_limit):
        # seed_limit: the episodes' seeds lie in [0, seed_limit) (BatchedPickEnv's)
        self.lo, self.hi, self.v = lo, hi, views
        # a start curriculum reads the steps taken by all E environments: E x this worker's
        self.curriculum, self.num_envs, self.steps = curriculum, num_envs or hi, 0
        self.robot_name, self.cluttered = robot_name, cluttered
        robot = get_robot(robot_name)
        self.sims = [PickSim(robot, config, grasp_source) for _ in range(lo, hi)]
        self.rngs = [stream(seed, i)
                     for i in range(lo, hi)]
        self.draws = [None] * (hi - lo)  # the training-pool seed of each current episode
        self.starts = [None] * (hi - lo)  # its robot start where a curriculum moved it
        self.seed_limit = seed_limit
        self.ext = None if extension is None else extension.start(lo, hi, self.sims, views,
                                                                   seed)
        self._convert = getattr(self.ext, "before_step", None)
        self._info_fields = [(k, f"_info_{k}") for k in INFO_KEYS]

    def _write_obs(self, i, obs):
        for k, val in obs.items():
            self.v[k][i] = val

    def _reset_many(self, js: list[int]) -> None:
        """Start new episodes in the environments lo + js (each from its own seed stream)."""
        first = []
        for j in js:
            seed = int(self.rngs[j].integers(self.seed_limit))
            self.draws[j] = seed
            episode = training_episode(self.robot_name, seed, self.cluttered)
            if self.curriculum is not None:
                moved = self.curriculum.start(episode, self.rngs[j], self.steps * self.num_envs)
                self.starts[j] = None if moved is episode else moved.start
                episode = moved
            obs, _ = self.sims[j].reset(episode)
            self._write_obs(self.lo + j, obs)
            first.append(obs)
        if self.ext is not None and js:
            self.ext.after_reset(js, first)

    def reset(self):
        js = []
        for j in range(self.hi - self.lo):
            i = self.lo + j
            if self.v["_reset"][i]:
                if self.v["_reseed"][i] >= 0:
                    seed = int(self.v["_reseed"][i])
                    self.rngs[j] = stream(seed, i)
                js.append(j)
        self._reset_many(js)

    def step(self):
        v = self.v
        self.steps += 1
        stepped, infos, dones = [], [], []
        actions = v["_action"][self.lo:self.hi]
        if self._convert is not None:
            actions = self._convert(actions)
        for j, sim in enumerate(self.sims):
            i = self.lo + j
            obs, rew, term, trunc, info = sim.step(actions[j])
            v["_reward"][i], v["_terminated"][i], v["_truncated"][i] = rew, term, trunc
            for k, name in self._info_fields:
                val = info.get(k, np.nan if k in _NAN_WHEN_MISSING else 0.0)
                v[name][i] = np.nan if val is None else float(val)
            stepped.append(obs)
            infos.append(info)
            dones.append(bool(term or trunc))
        if self.ext is not None:  # sees the ended episodes' last observations first
            self.ext.after_step(list(range(len(self.sims))), stepped, infos, dones)
        for j, (obs, done) in enumerate(zip(stepped, dones)):
            if not done:
                self._write_obs(self.lo + j, obs)
        self._reset_many([j for j, done in enumerate(dones) if done])


    def set_steps(self, steps: int) -> None:
        self.steps = int(steps)

    def get_state(self) -> bytes:
        """The worker's environments in flight, pickled: episode draws and their generators,
        each simulator's state (PickSim.get_state) and the extension's."""
        get = getattr(self.ext, "get_state", None)
        if self.ext is not None and get is None:
            raise TypeError(f"get_state: the extension {type(self.ext).__name__} has no "
                            "get_state()")
        return pickle.dumps({"rngs": self.rngs, "draws": self.draws, "starts": self.starts,
                             "steps": self.steps,
                             "sims": [sim.get_state() for sim in self.sims],
                             "ext": None if self.ext is None else get()})

    def set_state(self, blob: bytes) -> None:
        """Continue from a ``get_state`` of a worker with the same environments."""
        state = pickle.loads(blob)
        if len(state["sims"]) != len(self.sims):
            raise ValueError(f"set_state: {len(state['sims'])} environments saved, this worker "
                             f"has {len(self.sims)}")
        self.rngs, self.draws = state["rngs"], state["draws"]
        self.starts = state.get("starts", [None] * len(self.sims))
        self.steps = state.get("steps", 0)
        for sim, draw, start, s in zip(self.sims, self.draws, self.starts, state["sims"]):
            episode = training_episode(self.robot_name, draw, self.cluttered)
            sim.set_state(episode if start is None else replace(episode, start=start), s)
        if self.ext is not None:
            self.ext.set_state(state["ext"])


def _worker_main(conn, shm_name, layout, args, extension, curriculum, num_envs, seed_limit):
    shm = shared_memory.SharedMemory(name=shm_name)
    worker = None
    try:
        worker = _Worker(*args, views=_views(shm.buf, layout), extension=extension,
                         curriculum=curriculum, num_envs=num_envs, seed_limit=seed_limit)
        conn.send("ready")
        while True:
            cmd, arg = conn.recv()
            if cmd == "close":
                break
            try:
                out = getattr(worker, cmd)(*arg)
                conn.send(("ok", out))
            except Exception as err:  # report to the parent instead of dying silently
                conn.send(("error", repr(err)))
    finally:
        worker = None  # drop the array views before closing the block
        shm.close()


class WorkerDied(RuntimeError):
    """A worker process of a BatchedPickEnv ended while the environment was in use (killed,
    out of memory, crashed in native code); the environment is closed."""


class BatchedPickEnv:
    """E pick environments stepped in one call.

    Args:
        num_envs: E.
        robot: ``"fetch"`` or ``"b1z1"``.
        cluttered: training episode kind.
        config: task settings (PickConfig()).
        num_workers: worker processes (default: os.cpu_count()); 0 = in-process.
        seed: base seed of the per-environment episode generators.
        grasp_source: object-frame grasp annotations (must be picklable with workers).
        extension: an optional ``WorkerExtension`` run inside the workers beside the
            simulators (e.g. the graspability pipeline of gamma.rl), with shared arrays of
            its own (``extension.fields``, in ``self.extra``).
        start_curriculum: an optional gamma.sim.curriculum.StartCurriculum: episodes begun
            after t steps of every environment (E t env steps) start as near the target as
            it says for E t.
        training_pool: draw the episodes from the first this many seeds of the pinned
            training pool (None: all of it; gamma.sim.episodes.training_seed_limit).

    Attributes:
        action_dim: A = 3 + n_arm + 1.
        obs: dict name -> (E, ...) float32 arrays (views into shared memory, overwritten by
            each call; copy what you keep).
    """

    def __init__(self, num_envs: int, robot: str = "fetch", cluttered: bool = False,
                 config: PickConfig | None = None, num_workers: int | None = None,
                 seed: int = 0, grasp_source=mesh_annotation_source, extension=None,
                 start_curriculum=None, training_pool: int | None = None):
        if num_envs <= 0:
            raise ValueError(f"num_envs: must be positive, got {num_envs}")
        self.seed_limit = training_seed_limit(robot, cluttered, training_pool)
        config = config or PickConfig()
        workers = os.cpu_count() if num_workers is None else num_workers
        if workers < 0:
            raise ValueError(f"num_workers: must be >= 0, got {num_workers}")
        self.num_envs, self.robot, self.config = num_envs, robot, config
        own = None if extension is None else extension.action_dim
        self.action_dim = own or 3 + get_robot(robot).n_arm + 1
        self._layout = _layout(num_envs, robot, config,
                               None if extension is None else extension.fields, own)
        self._shm = shared_memory.SharedMemory(create=True, size=self._layout.nbytes)
        self._v = _views(self._shm.buf, self._layout)
        extra = () if extension is None else tuple(extension.fields)
        self.obs = {k: a for k, a in self._v.items() if not k.startswith("_") and k not in extra}
        self.extra = {k: self._v[k] for k in extra}
        self._procs, self._conns, self._local, self._bounds = [], [], None, []
        bounds = np.linspace(0, num_envs, min(workers, num_envs) + 1).astype(int)
        if workers == 0:
            self._local = _Worker(0, num_envs, robot, cluttered, config, seed, grasp_source,
                                  self._v, extension, start_curriculum, num_envs,
                                  self.seed_limit)
        else:
            ctx = mp.get_context("forkserver")
            self._bounds = list(itertools.pairwise(int(b) for b in bounds))
            for lo, hi in self._bounds:
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker_main, daemon=True, args=(
                    child, self._shm.name, self._layout,
                    (lo, hi, robot, cluttered, config, seed, grasp_source), extension,
                    start_curriculum, num_envs, self.seed_limit))
                p.start()
                child.close()  # the worker's end: once it dies, our end reads end-of-file
                self._procs.append(p)
                self._conns.append(parent)
            for k in range(len(self._conns)):
                if self._recv(k, "start") != "ready":
                    self.close()
                    raise RuntimeError(f"worker {k} failed to start")

    def _recv(self, k: int, cmd: str):
        """Worker k's answer to ``cmd``; WorkerDied (after closing the others) if it ended."""
        conn, proc = self._conns[k], self._procs[k]
        try:
            ready = mp.connection.wait([conn, proc.sentinel])
            if conn in ready:
                return conn.recv()
        except (EOFError, OSError):
            pass
        self._died(k, cmd)

    def _died(self, k: int, cmd: str):
        proc = self._procs[k]
        proc.join(timeout=1)
        code = proc.exitcode
        how = ("still running but unreachable" if code is None else
               f"killed by signal {-code}" if code < 0 else f"exit code {code}")
        lo, hi = self._bounds[k]
        self.close()
        raise WorkerDied(f"BatchedPickEnv worker {k} (pid {proc.pid}, environments {lo}.."
                         f"{hi - 1}) died during {cmd} ({how}); the other workers were closed")

    def _check_open(self) -> None:
        if self._shm is None:
            raise RuntimeError("BatchedPickEnv: the environment is closed")

    def _call(self, cmd: str, args=None) -> list:
        """Run ``cmd`` in every worker (worker k with ``args[k]`` when given); their results."""
        if self._local is not None:
            return [getattr(self._local, cmd)(*([] if args is None else [args[0]]))]
        for k, c in enumerate(self._conns):
            try:
                c.send((cmd, () if args is None else (args[k],)))
            except OSError:  # BrokenPipeError, ConnectionResetError: the worker is gone
                self._died(k, cmd)
        answers = [self._recv(k, cmd) for k in range(len(self._conns))]
        errors = [out for kind, out in answers if kind == "error"]
        if errors:
            raise RuntimeError(f"worker error during {cmd}: {errors[0]}")
        return [out for _, out in answers]

    def get_state(self) -> dict:
        """Every environment in flight, to continue exactly where it is (``set_state``):
        the shared arrays (observations, flags, the extension's fields) and each worker's
        episodes, generators and simulator states. Picklable; about 0.3 MB per environment
        with 64x64 images (measured with the learning environment's pipeline)."""
        self._check_open()
        return {"num_envs": self.num_envs,
                "shared": bytes(self._shm.buf[:self._layout.nbytes]),
                "workers": self._call("get_state")}

    def set_state(self, state: dict) -> None:
        """Continue from ``get_state`` of an environment built with the same arguments (the
        number of workers included)."""
        self._check_open()
        n = len(self._conns) if self._local is None else 1
        if state["num_envs"] != self.num_envs or len(state["workers"]) != n:
            raise ValueError(f"set_state: saved with {state['num_envs']} environments on "
                             f"{len(state['workers'])} workers, this one has {self.num_envs} "
                             f"on {n}")
        if len(state["shared"]) != self._layout.nbytes:
            raise ValueError("set_state: the saved shared arrays have another layout")
        self._call("set_state", state["workers"])
        self._shm.buf[:self._layout.nbytes] = state["shared"]

    def set_steps_taken(self, steps: int) -> None:
        """Set the steps every environment has taken (the clock of a start curriculum, which
        reads E x this), e.g. to a resumed run's when its environments start afresh."""
        self._check_open()
        if steps < 0:
            raise ValueError(f"steps: must be non-negative, got {steps}")
        n = len(self._conns) if self._local is None else 1
        self._call("set_steps", [int(steps)] * n)

    def reset(self, mask=None, seed: int | None = None) -> dict:
        """Start new episodes where ``mask`` (E,) bool is True (all when None); returns obs.

        ``seed``: restart the masked environments' episode generators from ``(seed, i)``
        (as at construction with that seed), so what follows does not depend on the past."""
        self._check_open()
        m = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
        if m.shape != (self.num_envs,):
            raise ValueError(f"mask: expected shape ({self.num_envs},), got {m.shape}")
        if seed is not None and seed < 0:
            raise ValueError(f"seed: must be non-negative, got {seed}")
        self._v["_reseed"][:] = -1 if seed is None else seed
        self._v["_reset"][:] = m
        self._call("reset")
        return self.obs

    def step(self, actions) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step every environment.

        Args:
            actions: (E, A) actions in [-1, 1].

        Returns:
            obs: dict of (E, ...) arrays (next episode's first observation where done).
            reward: (E,) float64.
            terminated: (E,) bool (grasp called).
            truncated: (E,) bool (step limit).
            info: dict INFO_KEYS -> (E,) float64 statistics of the step / ended episode.
        """
        self._check_open()
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.action_dim):
            raise ValueError(f"actions: expected shape ({self.num_envs}, {self.action_dim}), "
                             f"got {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if len(bad):  # checked before any environment steps
            raise ValueError(f"actions: non-finite values in environments {bad.tolist()}")
        # [-1, 1] is the action space; clipping here keeps large finite values finite in the
        # float32 buffer (the simulators clip to the same box)
        self._v["_action"][:] = np.clip(a, -1.0, 1.0)
        self._call("step")
        info = {k: self._v[f"_info_{k}"].copy() for k in INFO_KEYS}
        return (self.obs, self._v["_reward"].copy(), self._v["_terminated"].copy(),
                self._v["_truncated"].copy(), info)

    def close(self) -> None:
        """Stop the workers and free the shared memory."""
        for c in self._conns:
            try:
                c.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        self._procs, self._conns, self._local = [], [], None
        if self._shm is not None:
            self._v = self.obs = None
            self._shm.close()
            self._shm.unlink()
            self._shm = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
