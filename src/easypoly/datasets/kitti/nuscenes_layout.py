"""Scenes and key frames cut from KITTI sequences for the nuScenes-format export."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.errors import InputError

KITTI_HZ = 10


@dataclass(frozen=True)
class SceneLayout:
    """The KITTI frames behind the key frames of S scenes.

    ``names`` (S,) ``kitti-<sequence>-<chunk>``; ``sequence`` (S,) KITTI sequence names;
    ``first_frame`` (S,) KITTI frame of key frame 0; ``samples`` (S,) key frames per scene;
    ``step`` KITTI frames between key frames (5 at 2 Hz, 1 at 10 Hz); ``phase`` the KITTI frame
    of each sequence's first key frame (0 <= phase < step: at 2 Hz, phase 2 keys frames 2, 7,
    12, ...).
    """

    names: tuple[str, ...]
    sequence: tuple[str, ...]
    first_frame: np.ndarray
    samples: np.ndarray
    step: int
    phase: int = 0

    @property
    def key_dt(self) -> float:
        """Seconds between key frames."""
        return self.step / KITTI_HZ

    @property
    def max_samples(self) -> int:
        """T: key frames of the longest scene (the dense arrays' time axis)."""
        return int(self.samples.max())

    def frames(self, scene: int) -> np.ndarray:
        """(samples[scene],) KITTI frames of the key frames of ``scene``."""
        return self.first_frame[scene] + self.step * np.arange(self.samples[scene])

    def scenes_of(self, sequence: str) -> np.ndarray:
        """Indices (into ``names``) of the scenes cut from ``sequence``, in time order."""
        return np.flatnonzero(np.array(self.sequence) == sequence)

    def locate(
        self, sequence: str, frames: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the KITTI ``frames`` (N,) of ``sequence`` fall: (N,) bool, on a key frame; and
        for those, their scene (index into ``names``) and key frame within it."""
        frames = np.asarray(frames, dtype=np.int64)
        on_key = (frames >= self.phase) & ((frames - self.phase) % self.step == 0)
        key = (frames[on_key] - self.phase) // self.step
        scenes = self.scenes_of(sequence)
        starts = (self.first_frame[scenes] - self.phase) // self.step
        chunk = np.searchsorted(starts, key, side="right") - 1
        return on_key, scenes[chunk], key - starts[chunk]


def scene_chunks(n_keys: int, scene_samples: int) -> list[tuple[int, int]]:
    """(first key frame, key frames) of the scenes cut from a sequence of ``n_keys`` key frames.

    Consecutive chunks of ``scene_samples``; a last chunk shorter than ``scene_samples / 4``
    joins the previous scene (so scenes hold fewer than ``1.25 * scene_samples`` key frames).
    """
    starts = list(range(0, n_keys, scene_samples))
    if len(starts) > 1 and n_keys - starts[-1] < scene_samples / 4:
        starts.pop()
    return [(a, b - a) for a, b in zip(starts, [*starts[1:], n_keys], strict=True)]


def scene_layout(
    seqmap: list[tuple[str, int]], rate: int = 2, scene_samples: int = 40, phase: int = 0
) -> SceneLayout:
    """The scenes of the sequences of ``seqmap`` [(sequence, frames)] at ``rate`` key frames/s,
    the first key frame of each sequence at its KITTI frame ``phase``."""
    if rate < 1 or KITTI_HZ % rate:
        raise InputError(f"rate must divide {KITTI_HZ} (1, 2, 5 or 10 Hz), got {rate}")
    if scene_samples < 2:
        raise InputError(f"scene_samples must be at least 2, got {scene_samples}")
    step = KITTI_HZ // rate
    if not 0 <= phase < step:
        raise InputError(f"phase must be a KITTI frame in [0, {step}) at {rate} Hz, got {phase}")
    names, sequence, first, samples = [], [], [], []
    for seq, n_frames in seqmap:
        if n_frames <= phase:
            raise InputError(f"seqmap: sequence {seq} has {n_frames} frames (phase {phase})")
        n_keys = -(-(n_frames - phase) // step)
        for chunk, (start, count) in enumerate(scene_chunks(n_keys, scene_samples)):
            names.append(f"kitti-{seq}-{chunk:02d}")
            sequence.append(seq)
            first.append(phase + start * step)
            samples.append(count)
    return SceneLayout(
        names=tuple(names),
        sequence=tuple(sequence),
        first_frame=np.array(first, dtype=np.int64),
        samples=np.array(samples, dtype=np.int64),
        step=step,
        phase=phase,
    )
