"""A campaign's runs on Dask: a LocalCluster of one single-threaded worker process per core
(nothing to start beforehand), or an existing cluster at a scheduler's address.

Runs go to the workers as independent tasks; :func:`distributed.as_completed` hands back
each row as it finishes; rows are appended to the results directory in batches
(sitl/campaign_store.py) every ``batch`` rows or ``flush_s`` seconds, and on Ctrl-C before
the client goes. A worker that dies has its run rescheduled by Dask; a run that kills
workers repeatedly ends with its error in its row.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from sitl import campaign_store as store
from sitl.campaign_run import WarmUp, run_one
from sitl.campaign_spec import RunSpec


@dataclass
class Summary:
    total: int  # runs in the campaign
    skipped: int  # already done (--resume)
    finished: int  # rows written by this invocation
    errors: int
    passed: int
    workers: int
    wall_s: float  # from the first submission to the last row
    sim_s: float  # simulated robot-seconds flown
    run_wall_s: float  # the workers' time in the runs (sum)
    interrupted: bool = False

    @property
    def throughput(self) -> float:
        """Simulated robot-seconds per wall-second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    def lines(self) -> list[str]:
        run_speed = self.sim_s / self.run_wall_s if self.run_wall_s > 0 else 0.0
        eff = self.throughput / (self.workers * run_speed) if run_speed and self.workers else 0.0
        return [f"runs: {self.finished} finished this time ({self.passed} passed, {self.errors} errors), "
                f"{self.skipped} skipped as done, {self.total} in the campaign",
                f"wall time {self.wall_s:.1f} s on {self.workers} workers; {self.sim_s:.0f} simulated s: "
                f"{self.throughput:.1f} robot-s per wall-s; the runs on their workers "
                f"{run_speed:.1f}x real time; {eff:.0%} of workers x that (bench/bench_campaign.py: "
                f"against a run alone)"]


@contextmanager
def client_for(scheduler: str | None = None, workers: int | None = None):
    """A Dask client: on ``scheduler`` (an address, e.g. tcp://10.0.0.5:8786), else on a new
    LocalCluster (``workers`` processes, default one per core; loopback, no dashboard)."""
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="30s") as c:
            yield c
        return
    n = workers or os.cpu_count() or 1
    # The worker processes start with SIGINT ignored (inherited): Ctrl-C reaches this process
    # alone, which saves its rows and then closes the cluster.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        # no dashboard; the scheduler's own HTTP endpoint (health, metrics) on a free loopback port
        cl = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          scheduler_port=0, dashboard_address=None, silence_logs=logging.ERROR,
                          scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    with cl, Client(cl) as c:
        yield c


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _n_workers(client) -> int:
    return len(client.scheduler_info().get("workers", {})) or 1


def _register_warm_up(client) -> None:
    reg = getattr(client, "register_plugin", None) or client.register_worker_plugin
    reg(WarmUp(), name=WarmUp.name)


def execute(runs: Sequence[RunSpec], out: str, *, campaign: str = "", scheduler: str | None = None,
            workers: int | None = None, resume: bool = False, log_dir: str | None = None,
            batch: int = 20, flush_s: float = 15.0, progress: bool = True,
            on_row: Callable[[dict[str, Any]], None] | None = None,
            meta: dict[str, Any] | None = None) -> Summary:
    """Run ``runs`` not already in ``out`` (with ``resume``) and append their rows to ``out``;
    ``meta``: columns added to every row (the code's revision, for instance)."""
    from distributed import as_completed
    from tqdm import tqdm

    done = store.done_ids(out) if resume else set()
    todo = [r for r in dict((r.run_id, r) for r in runs).values() if r.run_id not in done]
    s = Summary(len(runs), len(runs) - len(todo), 0, 0, 0, 0, 0.0, 0.0, 0.0)
    if not todo:
        return s
    buf: list[dict[str, Any]] = []
    last = time.monotonic()
    with client_for(scheduler, workers) as client:
        _register_warm_up(client)
        s.workers = _n_workers(client)
        t0, last = time.perf_counter(), time.monotonic()
        futures = client.map(run_one, todo, campaign=campaign, log_dir=log_dir, pure=False)
        by_key = {f.key: r for f, r in zip(futures, todo)}
        bar = tqdm(total=len(runs), initial=s.skipped, unit="run", disable=not progress, smoothing=0.05)
        try:
            for fut, row in as_completed(futures, with_results=True, raise_errors=False):
                if isinstance(row, BaseException):  # a run whose worker died repeatedly
                    row = _error_row(by_key[fut.key], campaign, row)
                buf.append({**row, **(meta or {})})
                _count(s, row)
                bar.update(1)
                bar.set_postfix(passed=s.passed, errors=s.errors, refresh=False)
                if on_row is not None:
                    on_row(row)
                if len(buf) >= batch or time.monotonic() - last >= flush_s:
                    store.write_batch(out, buf)
                    buf, last = [], time.monotonic()
        except KeyboardInterrupt:
            s.interrupted = True
            client.cancel(futures)
        finally:
            store.write_batch(out, buf)
            bar.close()
            s.wall_s = time.perf_counter() - t0
    return s


def _count(s: Summary, row: dict[str, Any]) -> None:
    s.finished += 1
    s.errors += bool(row.get("error"))
    s.passed += bool(row.get("passed"))
    s.sim_s += row.get("sim_time_s") or 0.0
    s.run_wall_s += row.get("run_wall_s") or 0.0


def _error_row(r: RunSpec, campaign: str, exc: BaseException) -> dict[str, Any]:
    from sitl.campaign_run import base_row

    row = base_row(r, campaign)
    row.update(error=f"{type(exc).__name__}: {exc}", passed=False, fail_reasons="error")
    return row


def dask_map(fn: Callable, items: Sequence[Any], *, scheduler: str | None = None, workers: int | None = None,
             progress: bool = True, desc: str | None = None) -> list[Any]:
    """``[fn(x) for x in items]`` on the campaign engine (a LocalCluster of ``workers``
    processes, or the cluster at ``scheduler``), in the items' order, with a progress bar.
    The gain search's evaluations run on it the same way as a campaign's runs."""
    from distributed import as_completed
    from tqdm import tqdm

    if not items:
        return []
    with client_for(scheduler, workers) as client:
        _register_warm_up(client)
        futures = client.map(fn, list(items), pure=False)
        for _ in tqdm(as_completed(futures), total=len(futures), desc=desc, disable=not progress):
            pass
        return client.gather(futures)
