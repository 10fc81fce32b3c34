"""Episodes as Ray tasks: ``gamma eval --ray local|ADDRESS`` (an optional extra,
``pip install 'gamma-mm[cluster]'``).

``connect`` starts a local Ray cluster (no address) or joins a running one (an address such
as ``ray://head:10001`` or ``auto``); ``run`` submits one task per episode and hands each
record back as its task finishes, so the command appends records exactly as with the local
process pool, and the records are the same: an episode's record depends only on its
configuration and index (gamma.eval.runner.run_episode), not on where it ran.

On a remote cluster every node needs gamma installed (the same version as the driver; the
episode sets and checkpoints it ships are package data).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

_STARTED_HERE = False


def _ray():
    try:
        import ray
    except ImportError:
        raise ImportError("--ray needs Ray: pip install 'gamma-mm[cluster]' (or ray>=2.9)") \
            from None
    return ray


def connect(address: str | None = None, num_cpus: int | None = None) -> dict:
    """Start a local cluster (``address`` None; ``num_cpus`` worker slots, default all
    cores) or join the one at ``address``. Returns the cluster's resources."""
    global _STARTED_HERE
    ray = _ray()
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            _STARTED_HERE = True
        else:
            ray.init(address=address, log_to_driver=False)
    return dict(ray.cluster_resources())


def shutdown() -> None:
    """Stop the local cluster ``connect`` started (a joined cluster keeps running)."""
    global _STARTED_HERE
    ray = _ray()
    if ray.is_initialized():
        ray.shutdown()
    _STARTED_HERE = False


def run(worker: Callable, jobs: Iterable, done: Callable[[dict], None]) -> None:
    """Run ``worker(job)`` for every job as a Ray task (one CPU each) and call
    ``done(record)`` as each finishes (completion order)."""
    ray = _ray()
    if not ray.is_initialized():
        connect()
    task = ray.remote(num_cpus=1)(worker)
    pending = [task.remote(job) for job in jobs]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        done(ray.get(ready[0]))


__all__ = ["connect", "run", "shutdown"]
