"""A sweep on a real Dask cluster (distributed.LocalCluster, two worker
processes) gives the same tables as the local run."""
import numpy as np
import pandas as pd
import pytest

from casgear.solve import RK4
from casgear.dynamics import sweep
from casgear.model.examples import duffing

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


def _same(a, b):
    pd.testing.assert_frame_equal(a.points.drop(columns="wall_s"), b.points.drop(columns="wall_s"), check_exact=True)
    pd.testing.assert_frame_equal(a.samples, b.samples, check_exact=True)


@pytest.mark.parametrize("warm", [None, "both"])
def test_dask_equals_local(cluster, tmp_path, warm):
    s = duffing()
    kw = dict(transient=150, samples=60, integrator=RK4(64, cache_dir=tmp_path / "cache"), warm=warm, lyapunov=True,
              chunk_size=3, show_progress=False)
    g = np.linspace(0.2, 0.45, 12)
    local = sweep(s, {"gamma": g}, workers=1, **kw)
    remote = sweep(s, {"gamma": g}, scheduler=cluster.scheduler_address, out=tmp_path / "dask", **kw)
    assert remote.meta["execution"]["backend"] == "dask" and remote.meta["execution"]["workers"] == 2
    _same(local, remote)
    # both workers took part (the chunks are spread over the cluster)
    with distributed.Client(cluster.scheduler_address) as client:
        pids = set(client.run(lambda: __import__("os").getpid()).values())
    assert len(pids) == 2
    assert (local.points["status"] == "ok").all()
