"""Test-session set-up: the grasp annotations the suite reads (the on-disk cache that every
scene's GraspSR and every oracle detector reads) are computed first, on every core, when the
cache lacks some (a fresh machine); tests would otherwise compute them one at a time, on one
core, as their episodes first draw each object.

The user's built set files (``$GAMMA_SETS``, else the cache's ``sets/``) are set aside: the
suite reads the package's pinned sets and pools only.

``GAMMA_TEST_ANNOTATE`` picks what is annotated first: ``suite`` (default) the instances of
tests/data/suite_instances.json, ``all`` every instance of the training pool and of v2's
evaluation sets (what `gamma demo` and training read), ``none`` nothing."""

import json
import os
import time
from pathlib import Path

SUITE_INSTANCES = Path(__file__).parent / "data" / "suite_instances.json"


def pytest_sessionstart(session):
    # the suite checks the package's pinned sets and pools: sets a user built on this
    # machine (gamma sets build, in the cache's sets/) are not read
    import tempfile

    os.environ["GAMMA_SETS"] = tempfile.mkdtemp(prefix="gamma-test-sets-")
    from gamma.sim.episodes import V2_INSTANCES
    from gamma.sim.tasks.grasps import annotate_pool, pool_instances

    which = os.environ.get("GAMMA_TEST_ANNOTATE", "suite")
    if which not in ("suite", "all", "none"):
        raise ValueError(f"GAMMA_TEST_ANNOTATE: expected suite, all or none, got {which!r}")
    if which == "none":
        return
    if which == "all":
        first, count = V2_INSTANCES["eval"]
        instances = pool_instances() + pool_instances(count, first)
    else:
        instances = json.loads(SUITE_INSTANCES.read_text())["instances"]
    t0 = time.perf_counter()
    result = annotate_pool(workers=os.cpu_count() or 1, missing_only=True, instances=instances)
    computed = sum(1 for v in result.values() if v != "cached")
    if computed:
        print(f"\nannotated {computed} objects into the cache in "
              f"{time.perf_counter() - t0:.0f} s ({os.cpu_count()} processes)")
