"""The Ray engine: scenes as Ray tasks on a local instance or a cluster (Ray imported lazily)."""

from __future__ import annotations

import threading

from easypoly.errors import EasyPolyError, MissingExtraError
from easypoly.pipeline.chunks import Progress, SceneError, _chunks, _in_order, _run_chunk
from easypoly.pipeline.scene import SceneInput, SceneResult

#: seconds to reach a Ray cluster given by address before giving up (``connect_timeout``)
RAY_CONNECT_TIMEOUT = 30.0


def _ray_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a ``host:port`` / ``ray://host:port`` address, None for ``auto`` etc."""
    text = address.removeprefix("ray://")
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def probe_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Raise :class:`EasyPolyError` unless a TCP connection to ``address`` (``host:port`` or
    ``ray://host:port``; other forms, e.g. ``auto``, pass) opens within ``timeout`` seconds."""
    import socket

    where = _ray_host_port(address)
    if where is None:
        return
    try:
        socket.create_connection(where, timeout=timeout).close()
    except OSError as error:
        reason = "timed out" if isinstance(error, TimeoutError) else error.strerror or error
        raise EasyPolyError(
            f"--address {address}: cannot reach a Ray cluster there ({reason}); "
            "give the head node's host:port (ray start --head prints it)"
        ) from None


def _connect_ray(ray, address: str | None, timeout: float) -> None:
    """``ray.init``; with an address, give up after ``timeout`` seconds with a clear error
    (Ray itself retries a wrong address for ever)."""
    if address is None:
        ray.init(include_dashboard=False, log_to_driver=False)
        return
    probe_ray_address(address, timeout)
    outcome: dict[str, BaseException] = {}

    def init() -> None:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except BaseException as error:  # handed to the caller
            outcome["error"] = error

    import logging

    def not_about_sigterm(record: logging.LogRecord) -> bool:  # ray.init off the main thread
        return not str(record.msg).startswith("SIGTERM handler is not set")

    worker_log = logging.getLogger("ray._private.worker")
    worker_log.addFilter(not_about_sigterm)
    thread = threading.Thread(target=init, name="easypoly-ray-connect", daemon=True)
    thread.start()
    thread.join(timeout)
    worker_log.removeFilter(not_about_sigterm)
    if thread.is_alive():
        raise EasyPolyError(
            f"--address {address}: no answer from a Ray cluster within {timeout:g} s (is it "
            f"a Ray head's GCS port, running Ray {ray.__version__}?)"
        )
    if "error" in outcome:
        error = outcome["error"]
        if isinstance(error, Exception):
            raise EasyPolyError(f"--address {address}: {type(error).__name__}: {error}") from error
        raise error


def _run_ray(
    config,
    scenes: list[SceneInput],
    workers: int | None,
    address: str | None,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
    progress: Progress | None = None,
) -> list[SceneResult]:
    try:
        import ray
    except ImportError as error:
        raise MissingExtraError("ray", "--engine ray") from error
    if not ray.is_initialized():
        _connect_ray(ray, address, connect_timeout)
    remote = ray.remote(_run_chunk)
    config_ref = ray.put(config.to_dict())
    chunks = _chunks(scenes, workers or len(scenes))
    refs = [remote.remote(config_ref, chunk) for chunk in chunks]
    try:
        if progress is None:
            return [result for part in ray.get(refs) for result in part]
        finished: set[int] = set()
        position = {ref: j for j, ref in enumerate(refs)}

        def wait_some(pending: set[int]) -> list[int]:
            done, _ = ray.wait([refs[j] for j in pending], num_returns=1)
            finished.update(position[ref] for ref in done)
            return [position[ref] for ref in done]

        return _in_order(
            len(refs), lambda j: ray.get(refs[j]), finished.__contains__, wait_some,
            lambda j: len(chunks[j]), progress,
        )  # fmt: skip
    except ray.exceptions.RayTaskError as error:
        cause = getattr(error, "cause", None)
        if isinstance(cause, SceneError):
            raise SceneError(cause.scene, cause.error, cause.worker_traceback) from None
        raise
