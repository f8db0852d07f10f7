"""Basins and basin fractions on a real Dask cluster (distributed.LocalCluster,
two worker processes) give the labels and fractions of the run in this
process, and every worker takes part."""
import distributed  # a dependency (dask[distributed]): never skipped
import numpy as np
import pytest

from casgear.dynamics import basin_fractions, basins
from casgear.errors import InputError
from casgear.model.examples import duffing

# the bistable forced Duffing oscillator of tests/test_basins.py (two period-1 attractors)
SYSTEM = dict(delta=0.1, alpha=1.0, beta=1.0, gamma=0.3, omega=1.6)


@pytest.fixture(scope="module")
def cluster():
    # dashboard_address=":0": see tests/test_sweep_dask.py
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=40) as c:
        yield c


@pytest.mark.slow
def test_dask_basins_equal_local_and_resume(cluster, tmp_path):
    s = duffing(**SYSTEM)
    grid = {"x": (-3.0, 3.0, 16), "v": (-3.0, 3.0, 16)}
    local = basins(s, None, grid, base=[0.0, 0.0], chunk_size=32)
    with distributed.Client(cluster.scheduler_address) as watcher, distributed.get_task_stream(client=watcher) as ts:
        remote = basins(s, None, grid, base=[0.0, 0.0], chunk_size=32, scheduler=cluster.scheduler_address,
                        out=tmp_path / "d")
    # the scheduler's task stream: the chunk tasks ran on both workers
    workers = {r["worker"] for r in ts.data if str(r["key"]).startswith("_chunk_task")}
    assert len(workers) == 2
    # the merged result does not depend on where the chunks ran (each chunk is seeded with the first
    # chunk's attractors, merged in chunk order)
    np.testing.assert_array_equal(local.labels, remote.labels)
    assert [a.kind for a in local.attractors] == [a.kind for a in remote.attractors]
    assert remote.settings["scheduler"] == cluster.scheduler_address
    chunks = sorted((tmp_path / "d" / "chunks").glob("chunk_*.json"))
    assert len(chunks) == 8
    for f in chunks[5:]:
        f.unlink()
    again = basins(s, None, grid, base=[0.0, 0.0], chunk_size=32, scheduler=cluster.scheduler_address,
                   out=tmp_path / "d", resume=True)
    np.testing.assert_array_equal(local.labels, again.labels)


@pytest.mark.slow
def test_dask_fractions_equal_local(cluster):
    s = duffing(**SYSTEM)
    kw = dict(samples=200, box={"x": (-3.0, 3.0), "v": (-3.0, 3.0)}, seed=4, base=[0.0, 0.0], chunk_size=40)
    local = basin_fractions(s, None, **kw)
    with distributed.Client(cluster.scheduler_address) as client:  # a Client is accepted as well as an address
        remote = basin_fractions(s, None, scheduler=client, **kw)
    np.testing.assert_array_equal(local.labels, remote.labels)
    assert [a.fraction for a in local.attractors] == [a.fraction for a in remote.attractors]


def test_bad_scheduler_is_refused_before_any_work(tmp_path):
    s = duffing(**SYSTEM)
    with pytest.raises(InputError, match="scheduler = 'nohost'"):
        basins(s, None, {"x": (-1.0, 1.0, 4), "v": (-1.0, 1.0, 4)}, scheduler="nohost", out=tmp_path / "o")
    assert not (tmp_path / "o").exists()
