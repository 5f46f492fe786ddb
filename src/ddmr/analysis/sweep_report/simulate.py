"""Simulating a sweep's chunks, here or on a Dask cluster, each written as it completes."""

from __future__ import annotations

import io
import itertools

import numpy as np

from ...sweep.run import TRACE_PERIOD_S, build_runs, simulate_runs
from ..outputs import atomic_file
from .store import CHUNK_ARRAYS, SweepError, SweepState, file_sha256

_IN_FLIGHT = 256             # chunks submitted to a Dask cluster at a time


# ---------------------------------------------------------------------------- computing

def compute_chunk(resolved: dict, loop: str, start: int, stop: int, values: dict[str, list]) -> dict:
    """Metrics and position-error traces of runs ``start..stop`` with velocity loop ``loop``;
    ``values[key]`` lists the drawn values of those runs.

    A pure function of its arguments, so any process (a Dask worker included) computes the
    same numbers."""
    runs = build_runs(resolved, loop, values, first=start, count=stop - start)
    return simulate_runs(runs, trace_period_s=TRACE_PERIOD_S)


def _chunk_bytes(state: SweepState, loop: str, start: int, stop: int, res: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **{k: res[k] for k in CHUNK_ARRAYS}, fingerprint=np.array(state.fingerprint),
             loop=np.array(loop), start=np.array(start, dtype=np.int64), stop=np.array(stop, dtype=np.int64))
    return buf.getvalue()


def compute(state: SweepState, *, progress=None, scheduler: str | None = None) -> int:
    """Simulate every chunk not yet done, writing each as it completes; returns how many
    runs it simulated.

    With ``scheduler`` (a Dask scheduler address) the chunks run on that cluster's workers
    (each needs ddmr installed); results come back here and are written as they complete.
    """
    columns = state.columns

    def values(start, stop):
        return {k: c.take(start, stop) for k, c in columns.items()}

    jobs = state.todo()
    done = 0

    def store(loop, start, stop, res):
        nonlocal done
        data = _chunk_bytes(state, loop, start, stop, res)
        path = state.chunk_path(loop, start, stop, file_sha256(data))
        atomic_file(path, lambda p: p.write_bytes(data), root=state.directory)
        state.done.add((loop, start))
        state.paths[(loop, start)] = path
        done += stop - start
        if progress is not None:
            progress(stop - start)

    built, state.built = state.built, None      # (held no longer than needed)
    if scheduler is None:
        for loop, start, stop in jobs:
            if built is not None:
                res = simulate_runs(built.take(loop, start, stop), trace_period_s=TRACE_PERIOD_S)
            else:
                res = compute_chunk(state.resolved, loop, start, stop, values(start, stop))
            store(loop, start, stop, res)
        return done
    from dask.distributed import Client, as_completed

    from ...sweep.scheduler import CONNECT_TIMEOUT_S
    pending = iter(jobs)
    try:
        # (the address was checked before the directory was made: ddmr.sweep.scheduler)
        with Client(scheduler, timeout=CONNECT_TIMEOUT_S) as client:
            futures, running = {}, as_completed()

            def submit(job):
                loop, start, stop = job
                future = client.submit(compute_chunk, state.resolved, loop, start, stop, values(start, stop),
                                       pure=False)
                futures[future] = job
                running.add(future)

            for job in itertools.islice(pending, _IN_FLIGHT):     # a bounded number of chunks in flight
                submit(job)
            for future in running:
                store(*futures.pop(future), future.result())
                job = next(pending, None)
                if job is not None:
                    submit(job)
    except ImportError as exc:          # raised on a worker that lacks ddmr (or one of its modules)
        raise SweepError(f"{state.shown}: a Dask worker cannot import {exc.name or 'ddmr'} after {done:,} runs: "
                         "install ddmr on every worker (pip install 'ddmr[dask]'), then run ddmr sweep --resume "
                         f"{state.shown} --engine dask --scheduler ADDRESS") from None
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"{state.shown}: lost the Dask scheduler {scheduler} after {done:,} runs "
                         f"({exc.__class__.__name__}); what is done is kept: run ddmr sweep --resume "
                         f"{state.shown} --engine dask --scheduler ADDRESS to go on") from None
    return done
