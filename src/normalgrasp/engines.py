"""Where work runs: worker processes on this machine (``local``) or Ray actors (``ray``).

Both engines start each worker once and send it task after task, so a worker imports
normalgrasp and loads the compiled kernels once (on Ray: one actor per worker, not a task per
item). Each worker holds at most one task at a time, so a driver killed at any moment loses
only the tasks in flight, at most one per worker.

A task that raises, a worker that dies (a segmentation fault in a compiled kernel, the
out-of-memory killer) and a task that runs past ``timeout`` are each reported as that task's
error, and the worker is replaced; the other tasks go on.

``make_worker`` is a callable that builds, once in each worker, the function that runs one
task. For ``local`` it must pickle with the standard library (a module-level function or class,
or a ``functools.partial`` of one); Ray pickles it with cloudpickle, so a closure does too.
"""

from __future__ import annotations

import os
import time
from collections import deque
from typing import NamedTuple

from .errors import ConfigError, NormalGraspError, require

ENGINES = ("local", "ray")
THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Done(NamedTuple):
    """One finished task: its ``index`` in the task list, the worker's return ``value`` (None on
    failure), the one-line ``error`` (None on success), and whether it ran past the timeout."""

    index: int
    value: object
    error: "str | None"
    timed_out: bool = False


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def limit_threads(threads: "int | None") -> None:
    """Run numba's parallel loops and the BLAS/OpenMP libraries on ``threads`` threads in this
    process (None: leave their defaults). Set before numba is first imported, the variable
    also sizes numba's thread pool; after, :func:`numba.set_num_threads` still applies."""
    if threads is None:
        return
    import sys

    if "numba" not in sys.modules:
        for name in THREAD_VARIABLES:
            os.environ[name] = str(threads)
    import numba

    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def serve(make_worker, tasks, workers: "int | None" = None, *, engine: str = "local", address: "str | None" = None,
          threads: "int | None" = 1, timeout: "float | None" = None):
    """Run every task on ``workers`` long-lived workers; yield a :class:`Done` for each, in the
    order they finish.

    workers : number of workers (default: the CPUs of this machine, or of the Ray cluster
        divided by ``threads``).
    engine : ``local`` (processes on this machine) or ``ray`` (actors on the Ray cluster at
        ``address``, or on a local one started for this call when there is no address and no
        cluster is connected yet).
    threads : numba / BLAS threads per worker (None: the libraries' defaults); each Ray actor
        reserves that many CPUs.
    timeout : seconds one task may run before its worker is killed and replaced.
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got '{engine}'")
    if workers is not None and workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if threads is not None and threads < 1:
        raise ConfigError(f"threads must be >= 1, got {threads}")
    if address is not None and engine != "ray":
        raise ConfigError("an address is for the ray engine: add --engine ray")
    tasks = list(tasks)
    if not tasks:
        return
    if engine == "local":
        yield from _serve_local(make_worker, tasks, workers or cpu_count(), threads, timeout)
    else:
        yield from _serve_ray(make_worker, tasks, workers, address, threads, timeout)


def _failure(exc: BaseException) -> str:
    """A task's exception as one line: a NormalGraspError's message, others with their type."""
    if isinstance(exc, NormalGraspError):
        return str(exc)
    text = str(exc).splitlines()[0][:300] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _run_one(work, task):
    try:
        return work(task), None
    except Exception as exc:  # any failure of one task is that task's error, never the worker's end
        return None, _failure(exc)


# -- local: worker processes -------------------------------------------------------------------

def _local_main(conn, make_worker: bytes, threads) -> None:
    """A local worker: unpickle ``make_worker`` once its threads are limited (unpickling
    imports numba and NumPy's BLAS) and build the work function, say ``ready`` (or ``failed``
    and why), then answer each ``(index, task)`` with ``(index, value, error)`` until the
    driver closes the pipe."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    try:
        import pickle

        limit_threads(threads)
        work = pickle.loads(make_worker)()
    except Exception as exc:
        conn.send(("failed", _failure(exc)))
        return
    conn.send(("ready", None))
    while True:
        try:
            index, task = conn.recv()
        except (EOFError, OSError):  # the driver has gone
            return
        value, error = _run_one(work, task)
        try:
            conn.send((index, value, error))
        except (BrokenPipeError, OSError):
            return


class _Process:
    """A local worker process and its pipe; ``index`` is the task it holds, ``started`` when it
    was sent (a task's time starts once the worker is ready, not while it imports)."""

    def __init__(self, ctx, make_worker, threads):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_local_main, args=(child, make_worker, threads), daemon=True)
        self.proc.start()
        child.close()
        self.ready, self.index, self.started = False, None, 0.0

    def send(self, index, task) -> None:
        self.index, self.started = index, time.perf_counter()
        self.conn.send((index, task))

    def stop(self) -> None:
        self.conn.close()
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()


def _serve_local(make_worker, tasks, workers, threads, timeout):
    """Spawned processes (fresh interpreters, as Ray's workers are: nothing inherited from the
    driver's state), each sent one task at a time through its pipe."""
    import multiprocessing as mp
    import pickle
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    make_worker = pickle.dumps(make_worker)
    pending = deque(enumerate(tasks))
    pool = [_Process(ctx, make_worker, threads) for _ in range(min(workers, len(tasks)))]
    try:
        while pending or any(w.index is not None for w in pool):
            for w in pool:
                if w.ready and w.index is None and pending:
                    w.send(*pending.popleft())
            waiting = {w.conn: w for w in pool if w.index is not None or not w.ready}
            for conn in wait(list(waiting), timeout=1.0):
                w = waiting[conn]
                try:
                    message = conn.recv()
                except (EOFError, OSError):
                    w.proc.join()
                    if w.index is None:
                        raise NormalGraspError(f"a worker process ended as it started (exit code {w.proc.exitcode})")
                    yield Done(w.index, None, f"worker died (exit code {w.proc.exitcode})")
                    pool[pool.index(w)] = _Process(ctx, make_worker, threads)
                    continue
                if message[0] == "failed":
                    raise NormalGraspError(f"a worker could not start: {message[1]}")
                if message[0] == "ready":
                    w.ready = True
                    continue
                w.index = None
                yield Done(*message)
            for k, w in enumerate(pool):
                if w.index is not None and timeout is not None and time.perf_counter() - w.started > timeout:
                    index = w.index
                    w.stop()
                    pool[k] = _Process(ctx, make_worker, threads)
                    yield Done(index, None, f"timeout after {timeout:g} s", timed_out=True)
    finally:
        for w in pool:
            w.stop()


# -- ray: one actor per worker -----------------------------------------------------------------

class _Actor:
    """A Ray actor holding one work function for its whole life."""

    def __init__(self, make_worker: bytes, threads):
        from ray import cloudpickle

        limit_threads(threads)
        self.work = cloudpickle.loads(make_worker)()

    def ready(self) -> bool:
        return True

    def run(self, task):
        return _run_one(self.work, task)


def _serve_ray(make_worker, tasks, workers, address, threads, timeout):
    ray = require("ray", "ray")
    started = not ray.is_initialized()
    if started:
        import logging

        local_cpus = None if address else (workers or cpu_count()) * (threads or 1)
        try:
            ray.init(address=address, num_cpus=local_cpus, include_dashboard=False, logging_level=logging.WARNING,
                     log_to_driver=False)
        except Exception as exc:  # Ray raises several kinds (ConnectionError, ValueError, RuntimeError)
            where = f"the Ray cluster at '{address}'" if address else "a local Ray instance"
            raise NormalGraspError(f"cannot start or reach {where}: {_ray_cause(exc)}") from None
    try:
        cpus = threads or 1
        if workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)) // cpus)
        Actor = ray.remote(num_cpus=cpus, max_restarts=0, max_task_retries=0)(_Actor)
        from ray import cloudpickle

        # pickled here, unpickled by each actor once its threads are limited; through the object store once
        factory = ray.put(cloudpickle.dumps(make_worker))
        pending = deque(enumerate(tasks))
        actors, starting, running = {}, {}, {}  # slot -> actor; ready ref -> slot; result ref -> (slot, index, t0)

        def start(slot):  # an actor that may wait for a CPU: the others work meanwhile
            actors[slot] = Actor.remote(factory, threads)
            starting[actors[slot].ready.remote()] = slot

        def submit(slot):
            index, task = pending.popleft()
            running[actors[slot].run.remote(task)] = (slot, index, time.perf_counter())

        for slot in range(min(workers, len(tasks))):
            start(slot)
        while running or (pending and starting):
            ready, _ = ray.wait(list(running) + list(starting), num_returns=1, timeout=1.0)
            for ref in ready:
                if ref in starting:
                    slot = starting.pop(ref)
                    try:
                        ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        raise NormalGraspError(f"a Ray worker could not start: {_ray_cause(exc)}") from None
                    if pending:
                        submit(slot)
                    continue
                slot, index, _ = running.pop(ref)
                try:
                    value, error = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the actor, its process or its node is gone
                    yield Done(index, None, f"worker died ({_ray_cause(exc)})")
                    start(slot)
                    continue
                yield Done(index, value, error)
                if pending:
                    submit(slot)
            for ref, (slot, index, t0) in list(running.items()):
                if timeout is not None and time.perf_counter() - t0 > timeout:
                    del running[ref]
                    ray.kill(actors[slot])
                    start(slot)
                    yield Done(index, None, f"timeout after {timeout:g} s", timed_out=True)
    finally:
        if started:
            ray.shutdown()


def _ray_cause(exc) -> str:
    text = str(getattr(exc, "cause", None) or exc).strip().splitlines()
    return text[-1][:300] if text else type(exc).__name__
