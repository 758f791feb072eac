"""Running the records scanner over a submission's ``results`` object, in one or two threads."""

from __future__ import annotations

import os

import numpy as np

#: bytes of ``results`` read per scanner call (the progress bar moves between calls)
_SCAN_STEP = 16 << 20


def _grown(array: np.ndarray) -> np.ndarray:
    out = np.empty((2 * array.shape[0], *array.shape[1:]), dtype=array.dtype)
    out[: array.shape[0]] = array
    return out


class _Part:
    """One scanner's run over part of the ``results`` object, with its own outputs and state
    (:func:`._scan_records.scan_results`); it grows its arrays as they fill."""

    def __init__(self, buf, state, tables, with_ids: bool, capacity: int) -> None:
        self.buf, self.state, self.tables, self.with_ids = buf, state, tables, with_ids
        capacity = max(1024, capacity)
        self.vectors = [np.empty((capacity, w)) for w in (3, 3, 4, 2)]
        self.score = np.empty(capacity)
        self.code = np.empty(capacity, dtype=np.int64)
        self.id_span = np.empty((capacity if with_ids else 1, 3), dtype=np.int64)
        self.sample_key = np.empty((max(64, capacity // 64), 2), dtype=np.int64)
        self.sample_count = np.empty(self.sample_key.shape[0], dtype=np.int64)
        self.slow = np.empty((1024, 4), dtype=np.int64)
        self.stack = np.zeros(512, dtype=np.uint8)
        self.status = -1
        self.cancelled = False

    @property
    def pos(self) -> int:
        return int(self.state[_scan().S_POS])

    def run(self, stop: int) -> int:
        """Scan on until a sample ends at or past byte ``stop`` (``PAUSE``), the object ends
        (``DONE``) or the scanner gives up (``BAIL``); returns that status."""
        from easypoly.datasets.nuscenes._scan_records import scan_results

        scan = _scan()
        while True:
            status = scan_results(
                self.buf, self.state, stop, *self.tables, int(self.with_ids), *self.vectors,
                self.score, self.code, self.id_span, self.sample_key, self.sample_count,
                self.slow, self.stack,
            )  # fmt: skip
            if status == scan.FULL_SAMPLES:
                self.sample_key, self.sample_count = map(
                    _grown, (self.sample_key, self.sample_count)
                )
            elif status == scan.FULL_SLOW:
                self.slow = _grown(self.slow)
            elif status == scan.FULL_RECORDS:
                self.vectors = [_grown(v) for v in self.vectors]
                self.score, self.code = _grown(self.score), _grown(self.code)
                if self.with_ids:
                    self.id_span = _grown(self.id_span)
            else:
                self.status = status
                return status

    def run_steps(self, end: int, shown=None) -> int:
        """:meth:`run` in steps of :data:`_SCAN_STEP` bytes up to ``end`` (calling ``shown()``
        after each) until a status other than ``PAUSE``, :attr:`cancelled` or ``end``."""
        pause = _scan().PAUSE
        while True:
            status = self.run(min(self.pos + _SCAN_STEP, end))
            if shown is not None:
                shown()
            if status != pause or self.pos >= end or self.cancelled:
                return status

    def run_to_end(self) -> None:
        """Scan to the end of the object (the second thread's job)."""
        self.run_steps(len(self.buf))

    def columns(self) -> list[np.ndarray]:
        """sample_key, sample_count, translation, size, rotation, velocity, score, code,
        id_span of what was read (the numbers left to ``float()`` converted)."""
        scan = _scan()
        rows = int(self.state[scan.S_RECORDS])
        samples = int(self.state[scan.S_SAMPLES])
        numbers = [v[:rows] for v in self.vectors] + [self.score[:rows]]
        starts = (0, 3, 6, 10, scan.SCORE_COLUMN)
        for record, column, a, b in self.slow[: int(self.state[scan.S_SLOW])].tolist():
            which = max(k for k, s in enumerate(starts) if s <= column)
            value = float(bytes(self.buf[a:b]))
            if which == 4:
                numbers[4][record] = value
            else:
                numbers[which][record, column - starts[which]] = value
        ids = self.id_span[:rows] if self.with_ids else self.id_span[:0]
        return [self.sample_key[:samples], self.sample_count[:samples], *numbers,
                self.code[:rows], ids]  # fmt: skip

    def part(self) -> tuple:
        """(samples, translation, size, rotation, velocity, score, code, id_span) of what
        was read, and (sample_key, sample_count)."""
        sample_key, sample_count, *columns = self.columns()
        return (len(sample_count), *columns), (sample_key, sample_count)


def _scan():
    from easypoly.datasets.nuscenes import _scan

    return _scan


#: results objects larger than this are read by two threads, each from one half
PARALLEL_BYTES = 64 << 20


def _split_point(raw: bytes, start: int) -> int | None:
    """A byte after the middle of ``raw[start:]`` that looks like the start of a sample (after
    ``}],``: a record and its sample's list closed, a comma), or None. Only a guess: the first
    half's scanner checks that it ends a sample exactly there before the second half's result
    is used."""
    middle = start + (len(raw) - start) // 2
    found = raw.find(b'}],"', middle, middle + (1 << 20))
    return None if found < 0 else found + 3


def _scan_results(buf, raw, state, tables, with_ids, desc):
    """Run ``_scan_records.scan_results`` over the ``results`` object from ``state`` (with a second
    thread from the middle of a large one): its columns, or a string saying why not.
    ``state`` ends after the object."""
    import threading

    from easypoly import progress

    scan = _scan()
    n = len(buf)
    start = int(state[scan.S_POS])
    split = None
    if n - start > PARALLEL_BYTES and _threads() > 1:
        split = _split_point(raw, start)
    first = _Part(buf, state, tables, with_ids, (n - start) // (512 if split else 256))
    second = thread = None
    if split is not None:
        second_state = np.zeros_like(state)
        second_state[scan.S_POS], second_state[scan.S_NEED_MEMBER] = split, 1
        second = _Part(buf, second_state, tables, with_ids, (n - split) // 256)
        thread = threading.Thread(target=second.run_to_end, name="easypoly-scan", daemon=True)
        thread.start()
    merged = False
    try:
        with progress.bar(
            total=n, desc=desc or "", unit="B", unit_scale=True, show=desc is not None
        ) as bar:

            def shown() -> None:
                ahead = 0 if second is None else max(0, second.pos - split)
                bar.update(first.pos + ahead - bar.n)

            status = first.run_steps(n if split is None else split, shown)
            if second is not None:
                if status == scan.PAUSE and first.pos == split:  # a sample ends there
                    while thread.is_alive():
                        thread.join(0.1)
                        shown()
                    merged = second.status == scan.DONE
                if not merged:  # no sample started there, or an error after it: alone
                    second.cancelled = True
                    thread.join()
                    if status == scan.PAUSE:
                        status = first.run_steps(n, shown)
            bar.update(n - bar.n)
    finally:
        if thread is not None:
            second.cancelled = True  # a no-op once it is done
            thread.join()
    if not merged and status != scan.DONE:
        return f"not read by the fast path at byte {int(state[scan.S_FAIL_AT])}"
    part, (sample_key, sample_count) = first.part()
    parts = [part]
    if merged:  # two parts: concatenating the columns would cost more than reading them
        part, (more_keys, more_counts) = second.part()
        parts.append(part)
        sample_key = np.concatenate([sample_key, more_keys])
        sample_count = np.concatenate([sample_count, more_counts])
        state[scan.S_POS] = second.state[scan.S_POS]
        state[scan.S_KEY_COUNT] += second.state[scan.S_KEY_COUNT]
        state[scan.S_FLAGS] |= second.state[scan.S_FLAGS]
    return sample_key, sample_count, parts


def _threads() -> int:
    """Threads the scanner may use: 2 when a usable core is idle (the load average is below
    the cores less 1/2), else 1. On a busy machine the second thread only competes with the
    first: on the 2 shared cores of the build machine at load 3 it read slower."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - no load average
        load = 0.0
    return 2 if cores >= 2 and load < cores - 0.5 else 1
