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
    # dashboard_address=":0": the scheduler's HTTP server (started even without a dashboard) on a free
    # port; None means the default 8787, and a busy 8787 (another cluster on the machine) is a warning,
    # which this suite turns into an error
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=40) as c:
        yield c


def _same(a, b):
    pd.testing.assert_frame_equal(a.points.drop(columns="wall_s"), b.points.drop(columns="wall_s"), check_exact=True)
    pd.testing.assert_frame_equal(a.samples, b.samples, check_exact=True)


@pytest.mark.parametrize("warm", [None, "both"])
@pytest.mark.slow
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


@pytest.mark.slow
def test_cluster_losing_its_last_worker_reports_the_missing_points(tmp_path, monkeypatch):
    """A real scheduler (LocalCluster without workers of its own) and one
    worker process without a nanny (nothing restarts it), killed with
    SIGKILL after the first chunk: no raw FuturesCancelledError, a
    SweepIncompleteError naming the missing points, the finished chunks
    kept, and --resume on a live cluster computes exactly the rest."""
    import os
    import signal
    import subprocess
    import sys
    import threading
    import time

    from casgear.dynamics import load_sweep
    from casgear.errors import SweepIncompleteError

    monkeypatch.setenv("CASGEAR_DASK_NO_WORKERS_TIMEOUT", "3")
    s = duffing()
    kw = dict(transient=30000, samples=20, integrator=RK4(64, cache_dir=tmp_path / "cache"), chunk_size=1,
              show_progress=False)
    g = np.linspace(0.2, 0.45, 6)
    out = tmp_path / "sw"
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=":0", silence_logs=50) as c:
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", c.scheduler_address,
                                   "--no-nanny", "--nthreads", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
        try:
            with distributed.Client(c.scheduler_address) as client:
                client.wait_for_workers(1, timeout=60)

            def kill_after_first_chunk():
                deadline = time.monotonic() + 120
                while time.monotonic() < deadline and not list((out / "chunks").glob("*.points.parquet")):
                    time.sleep(0.05)
                worker.send_signal(signal.SIGKILL)

            killer = threading.Thread(target=kill_after_first_chunk, daemon=True)
            killer.start()
            with pytest.raises(SweepIncompleteError) as ei:
                sweep(s, {"gamma": g}, scheduler=c.scheduler_address, out=out, **kw)
            killer.join(5)
        finally:
            worker.kill()
            worker.wait(10)
    e = ei.value
    assert worker.returncode == -signal.SIGKILL
    assert 1 <= len(e.missing) <= 5 and e.n_points == 6
    assert "points missing" in str(e) and "--resume" in str(e) and "lost its workers" in str(e)
    assert "Traceback" not in str(e) and "FutureCancelledError" not in str(e)
    kept = len(list((out / "chunks").glob("*.points.parquet")))
    assert kept == 6 - len(e.missing) and len(e.result.points) == kept
    assert not (out / "points.parquet").exists()
    with pytest.warns(UserWarning, match="unfinished sweep"):
        part = load_sweep(out)
    assert not part.complete and sorted(set(part.points["point"]) | set(e.missing)) == list(range(6))
    # resume with local workers: only the missing chunks run, and the result is the uninterrupted one
    full = sweep(s, {"gamma": g}, out=out, resume=True, workers=1, **kw)
    assert full.meta["execution"]["resumed_chunks"] == kept and full.complete
    ref = sweep(s, {"gamma": g}, workers=1, **kw)
    _same(full, ref)
