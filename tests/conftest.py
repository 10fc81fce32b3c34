"""Test-session set-up: the grasp annotations of the object pool (the on-disk cache that
every scene's GraspSR and every oracle detector reads) are computed first, on every core,
when the cache lacks some (a fresh machine); tests would otherwise compute them one at a
time, on one core, as their episodes first draw each object."""

import os
import time


def pytest_sessionstart(session):
    from gamma.sim.tasks.grasps import annotate_pool

    t0 = time.perf_counter()
    result = annotate_pool(workers=os.cpu_count() or 1, missing_only=True)
    computed = sum(1 for v in result.values() if v != "cached")
    if computed:
        print(f"\nannotated {computed} objects of the pool into the cache in "
              f"{time.perf_counter() - t0:.0f} s ({os.cpu_count()} processes)")
