"""The Ray backend of the bench on a local two-CPU Ray cluster that the test starts.

Checks what a sweep on a cluster relies on: the same cells give the same records as the
local backend, a job whose worker process dies is run again, and the cache holds only
complete cells afterwards.
"""

import os
import sys

import pytest

ray = pytest.importorskip("ray", reason="the ray backend is the optional extra afford[ray] (part of dev)")

pytestmark = pytest.mark.slow


class CrashOnce:
    """Kills its own worker process the first time it runs (a node lost mid-cell), then
    evaluates the job as the bench does."""

    def __init__(self, marker: str):
        self.marker = marker

    def __call__(self, job):
        from afford.bench.engine.cells import _eval_job

        if not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(1)
        return _eval_job(job)


@pytest.fixture(scope="module")
def cluster():
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import this file
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_backend_matches_local_and_retries_a_killed_worker(tmp_path, cluster, tiny_overrides):
    from afford.bench.engine.cells import Cell, _map, load_cell, run_cells

    cell = Cell(("T1",), "oriented", 2, "ind", 1, epochs=2, overrides=tiny_overrides, noise_copies=0)
    (local,) = run_cells(tmp_path / "local", [cell], workers=1, progress=False, backend="local")
    cache = tmp_path / "ray"
    (on_ray,) = run_cells(cache, [cell], workers=2, progress=False, backend="ray")  # record, train, evaluate
    assert on_ray["outcomes"] == local["outcomes"] and on_ray["cell"] == local["cell"]

    (cache / "cells" / f"{cell.key}.json").unlink()
    marker = tmp_path / "crashed"
    policy_dirs = {"T1": str(cache / "policies" / cell.recipes()["T1"].name)}
    (retried,) = _map(CrashOnce(str(marker)), [(str(cache), cell, policy_dirs, False)], 2, "evaluate", False, "ray")
    assert marker.exists()  # the first attempt died
    assert retried["outcomes"] == local["outcomes"]
    assert [p.name for p in (cache / "cells").iterdir()] == [f"{cell.key}.json"]  # complete cells only
    assert load_cell(cache, cell)["outcomes"] == local["outcomes"]
    assert run_cells(cache, [cell], workers=2, progress=False, backend="ray")[0] == load_cell(cache, cell)
