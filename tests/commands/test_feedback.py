"""Feedback while a command runs: progress bars (on a terminal or when forced, off with
--quiet, never in the output files), logging with -v / -vv, and the demo's timing line with
numba's compilation apart from the tracking."""

from __future__ import annotations

import io
import re

import pytest

from easypoly import progress
from easypoly.cli import main
from easypoly.sim import simulate_world


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return simulate_world(tmp_path_factory.mktemp("feedback") / "world", scenes=3, samples=8)


def track_args(world, out, *extra) -> list[str]:
    return [
        "track", "--dataroot", str(world.dataroot), "--version", world.version,
        "--split", world.split, "--detections", str(world.detections_path),
        "--out", str(out), "--workers", "1", *extra,
    ]  # fmt: skip


class FakeTerminal(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.mark.parametrize(
    ("env", "tty", "quiet", "expected"),
    [
        (None, True, False, True),
        (None, False, False, False),
        (None, True, True, False),
        ("1", False, False, True),
        ("0", True, False, False),
        ("1", True, True, False),
    ],
)
def test_bars_follow_the_terminal_the_variable_and_quiet(monkeypatch, env, tty, quiet, expected):
    if env is None:
        monkeypatch.delenv(progress.ENV_PROGRESS, raising=False)
    else:
        monkeypatch.setenv(progress.ENV_PROGRESS, env)
    assert progress.wanted(quiet, FakeTerminal(tty)) is expected


def test_library_calls_draw_no_bars(capsys):
    with progress.bar(total=3, desc="x") as bar:
        bar.update(3)
    assert capsys.readouterr().err == ""
    with progress.switched(True):
        assert progress.enabled()
        with progress.bar(total=3, desc="shown") as bar:
            bar.update(3)
    assert not progress.enabled()
    assert "shown" in capsys.readouterr().err


def test_track_bars_on_and_off_write_the_same_files(world, tmp_path, monkeypatch, capsys):
    runs = {}
    for name, env, extra in (
        ("on", "1", ()),
        ("off", "0", ()),
        ("quiet", "1", ("--quiet",)),
        ("global-quiet", "1", ()),
    ):
        monkeypatch.setenv(progress.ENV_PROGRESS, env)
        out = tmp_path / name / "tracks.json"
        out.parent.mkdir()
        argv = track_args(world, out, *extra)
        if name == "global-quiet":
            argv = ["-q", *argv]
        assert main(argv) == 0
        runs[name] = (out.read_bytes(), out.with_suffix(".config.yaml").read_bytes())
        err = capsys.readouterr().err
        if name == "on":
            for label in ("reading detections.json", "tracking", "writing tracks.json"):
                assert label in err, label
            assert "scene" in err
        else:
            assert "tracking:" not in err and "%|" not in err
        if name != "quiet":
            assert re.search(r"tracked 3 scenes, 24 frames in .* numba warm-up", err)
    assert len(set(runs.values())) == 1


def test_eval_and_simulate_bars(world, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(progress.ENV_PROGRESS, "1")
    out = tmp_path / "tracks.json"
    assert main(track_args(world, out)) == 0
    capsys.readouterr()
    args = ["eval", "--dataroot", str(world.dataroot), "--version", world.version,
            "--split", world.split, "--results", str(out)]  # fmt: skip
    assert main(args) == 0
    printed = capsys.readouterr()
    assert "evaluating" in printed.err and "AMOTA" in printed.out
    assert main(["simulate", "--out", str(tmp_path / "w"), "--scenes", "1", "--samples", "3"]) == 0
    assert "simulating" in capsys.readouterr().err


def test_verbose_logs_steps_and_diagnostics(world, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(progress.ENV_PROGRESS, "0")
    out = tmp_path / "tracks.json"
    assert main(track_args(world, out)) == 0
    assert "info:" not in capsys.readouterr().err
    assert main(["-v", *track_args(world, out)]) == 0
    err = capsys.readouterr().err
    assert "easypoly track: info: read " in err and "numba warm-up" in err
    assert "debug:" not in err
    assert main([*track_args(world, out), "-vv"]) == 0  # after the command too
    err = capsys.readouterr().err
    assert "easypoly track: info: wrote" in err
    # a file the fast reader hands over says why, at -vv
    pretty = tmp_path / "pretty.json"
    pretty.write_text(world.detections_path.read_text().replace('"results"', '"re\\u0073ults"'))
    assert main(["-vv", *track_args(world, out)[:-4], "--detections", str(pretty), "--out",
                 str(out), "--workers", "1"]) == 0  # fmt: skip
    assert "read by the reference reader (an escaped or invalid key" in capsys.readouterr().err


def test_demo_times_compilation_apart_from_tracking(tmp_path, monkeypatch, capsys):
    import easypoly.pipeline.executors as executors
    import easypoly.pipeline.scene as scene

    calls = []
    real_warm, real_run = scene.warm_up, executors.run_scenes

    def warm(*args, **kwargs):
        calls.append("warm-up")
        return real_warm(*args, **kwargs)

    def run(*args, **kwargs):
        calls.append("tracking")
        return real_run(*args, **kwargs)

    monkeypatch.setattr(scene, "warm_up", warm)
    monkeypatch.setattr(executors, "run_scenes", run)
    assert main(["demo", "--scenes", "2", "--samples", "6"]) == 0
    out = capsys.readouterr().out
    assert calls == ["warm-up", "tracking"]
    assert re.search(r"read \S+ s, numba compile \S+ s, track \S+ s \(\d+ frames/s\)", out)
