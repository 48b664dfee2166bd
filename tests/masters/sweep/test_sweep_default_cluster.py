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
