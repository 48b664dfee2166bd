"""The sweep's default cluster (docs/sweep.md: no --scheduler, no --workers): a LocalCluster of one
single-threaded worker process per core, on loopback. Quick: the local end-to-end sweep that
shows it too (test_sweep_local.py) is in the full tier only."""

from __future__ import annotations

import os

from escmrac.masters.sweep.runner import start_client


def test_the_default_local_cluster_has_one_single_threaded_worker_process_per_core():
    client, cluster = start_client(None, None)
    try:
        workers = client.scheduler_info()["workers"].values()
        pids = set(client.run(os.getpid).values())
    finally:
        client.close()
        cluster.close()
    assert len(workers) == os.cpu_count()
    assert [w["nthreads"] for w in workers] == [1] * os.cpu_count()
    assert len(pids) == os.cpu_count() and os.getpid() not in pids  # processes of their own
    assert all(w["host"] == "127.0.0.1" for w in workers)


def test_the_local_cluster_does_not_retry_a_run_that_killed_its_worker(monkeypatch):
    """docs/sweep.md: the local cluster sets distributed.scheduler.allowed-failures = 0 and listens
    on 127.0.0.1 only (its dashboard too); one thread per worker. LocalCluster and Client are stubs
    that record the configuration they were created under."""
    import dask
    import distributed

    seen = {}

    def cluster(**kw):
        seen.update(kw, allowed_failures=dask.config.get("distributed.scheduler.allowed-failures"))
        return "cluster"

    monkeypatch.setattr(distributed, "LocalCluster", cluster)
    monkeypatch.setattr(distributed, "Client", lambda c: ("client", c))
    assert start_client(None, 3) == (("client", "cluster"), "cluster")
    assert seen["allowed_failures"] == 0 and seen["n_workers"] == 3 and seen["threads_per_worker"] == 1
    assert seen["host"] == "127.0.0.1" and seen["dashboard_address"].startswith("127.0.0.1:")
    assert seen["processes"] is True
    assert dask.config.get("distributed.scheduler.allowed-failures") != 0  # only for the local cluster
