"""The sweep's default cluster (docs/sweep.md: no --scheduler, no --workers): a LocalCluster of one
single-threaded worker process per core, on loopback. Quick: the local end-to-end sweep that
shows it too (test_sweep_local.py) is in the full tier only."""

from __future__ import annotations

import os
import signal

from escmrac.masters.sweep.runner import start_client


def test_the_default_local_cluster_has_one_single_threaded_worker_process_per_core():
    """Also docs/sweep.md: the local cluster does not retry a run that killed its worker
    (distributed.scheduler.allowed-failures = 0, for this cluster only), listens on 127.0.0.1
    (its dashboard too), and its workers ignore Ctrl-C (the sweep stops them)."""
    import dask

    client, cluster = start_client(None, None)
    try:
        workers = client.scheduler_info()["workers"].values()
        pids = set(client.run(os.getpid).values())
        allowed = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures)
        scheduler = client.scheduler.address
        dashboard = client.dashboard_link if "dashboard" in client.scheduler_info()["services"] else None
        sigint = set(client.run(lambda: signal.getsignal(signal.SIGINT)).values())
    finally:
        client.close()
        cluster.close()
    assert len(workers) == os.cpu_count()
    assert [w["nthreads"] for w in workers] == [1] * os.cpu_count()
    assert len(pids) == os.cpu_count() and os.getpid() not in pids  # processes of their own
    assert all(w["host"] == "127.0.0.1" for w in workers)
    assert allowed == 0 and dask.config.get("distributed.scheduler.allowed-failures") != 0
    assert sigint == {signal.SIG_IGN}, sigint
    assert scheduler.startswith("tcp://127.0.0.1:"), scheduler
    assert dashboard is None or dashboard.startswith("http://127.0.0.1:"), dashboard
