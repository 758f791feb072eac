"""Scene animations: a view redrawn frame by frame into a GIF or MP4, with a progress bar.

GIFs are written by Pillow; MP4s by ffmpeg when it is installed, a GIF beside them otherwise.
"""

from __future__ import annotations

import os
import secrets
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from easypoly.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from easypoly.viz.outcomes import SplitErrors
    from easypoly.viz.scene import SceneFrames

FORMATS = (".gif", ".mp4")


def ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg executable."""
    from matplotlib import animation

    return animation.writers.is_available("ffmpeg")


def animation_path(out: str | os.PathLike[str]) -> Path:
    """Where the animation goes: ``out`` itself, or ``out`` with ``.gif`` for an ``.mp4``
    without ffmpeg (a note says so on stderr)."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise InputError(f"{out}: an animation is written as .gif or .mp4")
    if out.suffix.lower() == ".mp4" and not ffmpeg_available():
        gif = out.with_suffix(".gif")
        print(f"easypoly viz: ffmpeg not found, writing {gif} instead of {out}", file=sys.stderr)
        return gif
    return out


def write_animation(
    fig: Figure,
    draw: Callable[[int], None],
    frames: Sequence[int],
    out: str | os.PathLike[str],
    *,
    fps: float = 2.0,
    progress: bool = True,
) -> Path:
    """Call ``draw(k)`` for each of ``frames`` and write the figure after each call as one
    frame of ``out`` (.gif: Pillow; .mp4: ffmpeg when found, else a .gif beside it), written to
    a temporary file then renamed; returns the path written."""
    from matplotlib import animation
    from tqdm import tqdm

    path = animation_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".mp4":
        writer = animation.FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
    else:
        writer = animation.PillowWriter(fps=fps)
    tmp = path.parent / f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}{path.suffix}"
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))  # the umask's mode
    try:
        with writer.saving(fig, tmp, fig.dpi):
            for k in tqdm(frames, desc=path.name, unit="frame", disable=not progress, leave=False):
                draw(k)
                writer.grab_frame()
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _frame_range(n: int, frames: Sequence[int] | None) -> list[int]:
    chosen = list(range(n)) if frames is None else [int(k) for k in frames]
    bad = [k for k in chosen if not 0 <= k < n]
    if bad:
        raise InputError(f"frame {bad[0]} is not in the scene (frames 0 to {n - 1})")
    return chosen


def animate_scene(
    scene: SceneFrames,
    out: str | os.PathLike[str],
    *,
    frames: Sequence[int] | None = None,
    fps: float = 2.0,
    progress: bool = True,
    dpi: float = 80,
    **view,
) -> Path:
    """Write the bird's-eye view (:func:`easypoly.viz.bev.plot_frame`'s options in ``view``)
    of ``frames`` (default: all) of ``scene`` as a GIF or MP4."""
    from easypoly.viz.bev import bev_figure

    fig, bev = bev_figure(scene, dpi=dpi, **view)
    return write_animation(fig, bev.draw, _frame_range(len(scene), frames), out, fps=fps,
                           progress=progress)  # fmt: skip


def animate_errors(
    errors: SplitErrors,
    scene: str | int,
    out: str | os.PathLike[str],
    *,
    frames: Sequence[int] | None = None,
    fps: float = 2.0,
    progress: bool = True,
    dpi: float = 80,
    **view,
) -> Path:
    """Write the error view (:func:`easypoly.viz.errors.plot_errors`'s options in ``view``) of
    ``frames`` (default: all) of ``scene`` as a GIF or MP4."""
    from easypoly.viz.errors import error_figure

    fig, ev = error_figure(errors, scene, dpi=dpi, **view)
    return write_animation(fig, ev.draw, _frame_range(len(ev.frames), frames), out, fps=fps,
                           progress=progress)  # fmt: skip
