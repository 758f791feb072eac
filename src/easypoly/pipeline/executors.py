"""Executors: run :func:`~easypoly.pipeline.scene.run_scene` over many scenes.

Three engines give the same result (same boxes, same ids, same order):

* ``serial``: in this process;
* ``process``: a local process pool (``workers`` processes, see :func:`default_workers`);
* ``ray``: Ray tasks, on a local instance or the cluster at ``address``
  (:mod:`easypoly.pipeline.ray_engine`; Ray imported lazily).

Results are always merged in scene order. A failing scene raises :class:`SceneError` naming the
scene and carrying the worker's traceback; no error is swallowed.

Pool workers die with their parent: on Linux the kernel kills them when it dies (SIGKILL
included, ``prctl(PR_SET_PDEATHSIG)``), and everywhere each worker exits when its parent
changes; they ignore Ctrl-C (which the terminal sends to them too), and an exception in the
parent (an error, Ctrl-C, SIGTERM through :mod:`easypoly.interrupts`) stops them at once.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Sequence

from easypoly.errors import EasyPolyError
from easypoly.pipeline.chunks import Progress, SceneError, _chunks, _in_order, _run_chunk
from easypoly.pipeline.ray_engine import RAY_CONNECT_TIMEOUT, _run_ray, probe_ray_address
from easypoly.pipeline.scene import SceneInput, SceneResult, as_config

__all__ = [
    "ENGINES",
    "POOL_MIN_FRAMES",
    "RAY_CONNECT_TIMEOUT",
    "Progress",
    "SceneError",
    "default_workers",
    "plan_workers",
    "probe_ray_address",
    "run_scenes",
    "usable_cores",
]

ENGINES = ("serial", "process", "ray")

#: seconds between the main thread's checks for signals while it waits for pool workers
_POLL_S = 0.2
#: [plain config, chunks of scenes] of the process pool being started: forked workers read
#: their chunk here rather than have it pickled to them (150 MB for a nuScenes-val-sized world)
_INHERITED: list = []


def _run_inherited_chunk(j: int) -> list[SceneResult]:
    """:func:`_run_chunk` of chunk ``j`` of :data:`_INHERITED`, in a forked worker."""
    plain, chunks = _INHERITED
    return _run_chunk(plain, chunks[j])


#: the default pool runs serially below this many frames: starting workers (each loads the
#: numba kernels) and pickling scenes cost more than tracking a small world takes
POOL_MIN_FRAMES = 2000


def usable_cores() -> int:
    """Number of cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def default_workers(n_scenes: int | None = None, n_frames: int | None = None) -> int:
    """The default pool size: 1 (serial) on 2 cores or fewer, and for fewer than
    :data:`POOL_MIN_FRAMES` frames; otherwise one process per core but one (the parent
    unpickles the results meanwhile), at most one per scene.

    Measured with ``benchmarks/track_speed.py`` on 2 shared cores: a 2-worker pool tracked
    400, 1,600 and 6,000 frames slower than one process (README, "Errors and guarantees").
    """
    cores = usable_cores()
    if cores <= 2 or (n_frames is not None and n_frames < POOL_MIN_FRAMES):
        return 1
    return max(1, min(cores - 1, n_scenes if n_scenes is not None else cores))


def plan_workers(
    requested: int | None, n_scenes: int, engine: str = "process", n_frames: int | None = None
) -> tuple[int, str | None]:
    """(workers to use, a note to print or None) for ``requested`` (None: the default,
    :func:`default_workers` of ``n_scenes`` and ``n_frames``).

    ``process``: capped at the scenes and the usable cores (a pool larger than either only
    adds processes); ``ray``: at the scenes (one task per scene at most); ``serial``: 1.
    """
    if requested is not None and requested < 1:
        raise EasyPolyError(f"--workers must be at least 1, got {requested}")
    if engine == "serial":
        return 1, None
    if engine == "ray":
        if requested is None or requested <= max(n_scenes, 1):
            return (requested or max(n_scenes, 1)), None
        cap = max(n_scenes, 1)
        return cap, f"--workers {requested} capped at {cap}: {n_scenes} scenes"
    if requested is None:
        return default_workers(n_scenes, n_frames), None
    cores = usable_cores()
    cap = max(1, min(n_scenes, cores))
    if requested <= cap:
        return requested, None
    return cap, f"--workers {requested} capped at {cap}: {n_scenes} scenes, {cores} usable cores"


def run_scenes(
    config,
    scenes: Sequence[SceneInput],
    *,
    engine: str = "serial",
    workers: int | None = None,
    address: str | None = None,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
    progress: Progress | None = None,
) -> list[SceneResult]:
    """Track every scene; return the results in the order of ``scenes``.

    ``config``: a TrackerConfig or its plain-dict form; workers receive the plain dict.

    ``workers``: processes for ``process`` (default :func:`default_workers`; capped by
    :func:`plan_workers`); for ``ray`` the number of tasks the scenes are split into (default:
    one task per scene). ``address``: the Ray cluster to join (``None`` starts or reuses a local
    instance); ``connect_timeout``: seconds to reach it before an :class:`EasyPolyError`.

    ``progress``: called in this thread with the number of scenes just finished (1 after each
    scene when serial; a chunk's scenes when a worker or Ray task returns it), e.g. a progress
    bar's ``update``; it sees every scene once and changes nothing in the results.
    """
    if engine not in ENGINES:
        raise EasyPolyError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    if workers is not None and workers < 1:
        raise EasyPolyError(f"--workers must be at least 1, got {workers}")
    scenes = list(scenes)
    if not scenes:
        return []
    config = as_config(config)
    if engine == "process":
        n_frames = sum(len(scene.frames) for scene in scenes)
        workers, _ = plan_workers(workers, len(scenes), "process", n_frames)
        if workers > 1 and len(scenes) > 1:
            return _run_process_pool(config, scenes, workers, progress)
        engine = "serial"
    if engine == "serial":
        return _run_chunk(config, scenes, progress)
    return _run_ray(config, scenes, workers, address, connect_timeout, progress)


# ----------------------------------------------------------------------------- process pool


def _init_worker(parent_pid: int) -> None:
    """Pool worker start-up: die with the parent, leave Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us (Ctrl-C hits the group)
    for name in ("SIGTERM", "SIGHUP"):  # forked: drop the parent's Python handlers, keep
        sig = getattr(signal, name, None)  # what is ignored (nohup)
        if sig is not None and callable(signal.getsignal(sig)):
            signal.signal(sig, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: killed with it
        except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(
        target=_watch_parent, args=(parent_pid,), name="easypoly-parent-watch", daemon=True
    ).start()


def _watch_parent(parent_pid: int, interval: float = 0.5) -> None:
    """Exit the worker once its parent is gone (it is re-parented): for systems without
    PR_SET_PDEATHSIG."""
    while True:
        time.sleep(interval)
        if os.getppid() != parent_pid:
            os._exit(1)


def _stop_pool(pool) -> None:
    """Stop a pool now: cancel what has not started, terminate the workers, reap them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + 5.0
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():  # pragma: no cover - ignored SIGTERM
            process.kill()
            process.join(1.0)


def _run_process_pool(
    config, scenes: list[SceneInput], workers: int, progress: Progress | None = None
) -> list[SceneResult]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # Several chunks per worker balance uneven scenes while keeping pickling overhead low.
    chunks = _chunks(scenes, 4 * workers)
    # fork (where available) lets workers inherit the imported modules and compiled kernels;
    # not after Ray started in this process (its threads and sockets do not survive a fork).
    ray = sys.modules.get("ray")
    fork = "fork" in multiprocessing.get_all_start_methods() and not (
        ray is not None and ray.is_initialized()
    )
    context = multiprocessing.get_context("fork" if fork else "spawn")
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(chunks)),
        mp_context=context,
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    try:
        plain = config.to_dict()
        if fork:  # the workers inherit the scenes (forked below, at the first submit)
            _INHERITED[:] = [plain, chunks]
            futures = [pool.submit(_run_inherited_chunk, j) for j in range(len(chunks))]
        else:
            futures = [pool.submit(_run_chunk, plain, chunk) for chunk in chunks]

        def wait_some(pending: set[int]) -> list[int]:
            # never block without a timeout: a signal the kernel hands to one of the pool's
            # threads does not wake a main thread blocked on a lock, and its Python handler
            # (Ctrl-C, SIGTERM) only runs once the main thread wakes
            while True:
                done, _ = wait([futures[j] for j in pending], _POLL_S, FIRST_COMPLETED)
                if done:
                    return [j for j in pending if futures[j] in done]

        def get(j: int) -> list[SceneResult]:
            while not futures[j].done():
                wait_some({j})
            return futures[j].result()

        results = _in_order(
            len(futures), get, lambda j: futures[j].done(), wait_some,
            lambda j: len(chunks[j]), progress,
        )  # fmt: skip
    except BrokenProcessPool as error:
        _stop_pool(pool)
        raise EasyPolyError(
            "a worker process died while tracking (killed by a signal, or out of memory?); "
            "try fewer --workers"
        ) from error
    except BaseException:
        _stop_pool(pool)
        raise
    finally:
        _INHERITED.clear()
    pool.shutdown(wait=True)
    return results
