"""Stopping a study (orchestrator.study.execution._stop) waits for its runs as long as they
keep ending: a run queued on a worker behind a running one ends "not run" once it gets the
worker, even when the running one takes longer than the grace to stop (a loaded machine).
An in-process Dask cluster of one single-threaded worker; the tasks poll the study's event
as the real ones do."""
import time
from types import SimpleNamespace

import pytest

distributed = pytest.importorskip("distributed")

from orchestrator.study import execution  # noqa: E402


def _task(name: str, stop_after: float, start_after: float):
    """A run: ``start_after`` s to get going (its FMUs written, on a loaded machine), then
    "not run" when the study was stopped before it started, else it runs until the event is
    set and then takes ``stop_after`` s to stop (its process ending)."""
    time.sleep(start_after)
    event = distributed.Event(name)
    if event.is_set():
        return {"status": "not run", "message": ""}
    while not event.is_set():
        time.sleep(0.02)
    time.sleep(stop_after)
    return {"status": "interrupted", "message": "interrupted by SIGTERM at t = 1 s"}


@pytest.mark.slow      # about 4 s of waiting
def test_a_run_queued_behind_a_slow_stopping_one_is_recorded_not_run():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        name = "stop-test"
        distributed.Event(name, client=client)
        # each step (1.2 s) within the grace of 2 s, the two together beyond it
        running = {key: client.submit(_task, name, 1.2, 1.2, key=key, pure=False) for key in ("first", "queued")}
        time.sleep(1.5)                               # "first" is polling, "queued" waits for the worker
        results = {}
        ex = SimpleNamespace(client=client, stop_names=[name])
        execution._stop(ex, running, results, say=lambda m: None, grace=2.0)
    assert results["queued"] == {"status": "not run", "message": ""}
    assert results["first"]["status"] == "interrupted"
    assert "interrupted by SIGTERM at t = 1 s" in results["first"]["message"]   # its own result, in time
