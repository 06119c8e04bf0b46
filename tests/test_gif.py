"""`gaitbounce view --gif OUT`: an animated GIF of one cycle (side view with the overlay), read
back with Pillow: frame count, size, delay, loop, frames that differ, the body's pitch, the same
bytes for the same inputs (issue 18, item 9)."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image, ImageSequence

from gaitbounce.cli import main
from gaitbounce.commands.viewing import DEFAULT_VIEW_SOIL
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import get_soil
from gaitbounce.viewer.gif import PANEL_SIZE_PX, export_gif, gif_frame_plan
from gaitbounce.viewer.motion import gait_motion

BODY = np.array([0xE0, 0x7B, 0x1F])  # gif.BODY_COLOR


def _frames(path) -> list[np.ndarray]:
    with Image.open(path) as image:
        assert image.format == "GIF"
        return [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(image)]


def _top_of_body(frame: np.ndarray) -> int:
    """Topmost image row (of the left panel) holding the body's orange."""
    mask = (np.abs(frame - BODY).max(axis=-1) < 40)[:, : PANEL_SIZE_PX[0]]
    return int(np.nonzero(mask)[0].min())


def test_view_gif_writes_one_looping_cycle_whose_frames_move(tmp_path):
    out = tmp_path / "swimming.gif"
    done = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "view", "swimming", "--gif", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    # 169 samples shown at 49.85 Hz (a 3.39 s cycle, its end the next start), every 2nd
    assert done.stdout.splitlines()[-1].endswith("; 85 frames, 40 ms apart, looping)")
    frames = _frames(out)
    assert len(frames) == 85
    with Image.open(out) as image:
        assert image.size == PANEL_SIZE_PX
        assert image.info["loop"] == 0 and image.info["duration"] == 40
    changes = [np.abs(a - b).max() for a, b in itertools.pairwise(frames)]
    assert min(changes) > 0  # every frame differs from the one before (the time at least)
    # the body pitches: at the peak bounce its front stands higher than at the start (B = 0)
    motion = gait_motion_for("swimming")
    peak = int(np.argmax(motion.bounce_rad)) // 2  # frame j shows sample 2 j
    assert _top_of_body(frames[peak]) < _top_of_body(frames[0]) - 40


def gait_motion_for(name: str, offset_x: float = 0.0):
    from gaitbounce.model.robot import Robot

    soil = get_soil(DEFAULT_VIEW_SOIL)
    return gait_motion(Robot.default(), Gait.preset(name), soil, offset_m=(offset_x, 0.0, 0.0))


def test_compare_gifs_are_panels_side_by_side_and_the_same_bytes_each_time(robot, tmp_path):
    motions = [gait_motion_for("probe"), gait_motion_for("swimming", 0.35)]
    times, delay = gif_frame_plan(motions, speed=4.0)
    assert delay == 40 and len(times) == 22  # 170 samples at 4 x 50 Hz: every 8th, 40 ms
    first = export_gif(robot, motions, tmp_path / "a.gif", speed=4.0)
    second = export_gif(robot, motions, tmp_path / "b.gif", speed=4.0)
    assert first.read_bytes() == second.read_bytes()
    frames = _frames(first)
    assert len(frames) == 22
    assert frames[0].shape == (PANEL_SIZE_PX[1], 2 * PANEL_SIZE_PX[0], 3)
    # the right panel (swimming) keeps moving after the probe's shorter cycle has wrapped
    half = PANEL_SIZE_PX[0]
    assert np.abs(frames[12][:, half:] - frames[13][:, half:]).max() > 0


def test_a_gif_that_cannot_be_written_is_one_error_line_and_nothing_else(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("keep me")
    assert main(["view", "probe", "--speed", "8", "--gif", str(blocker / "out.gif")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "out.gif" in err[0]
    assert blocker.read_text() == "keep me"
    with pytest.raises(SystemExit):
        main(["view", "probe", "--gif", str(tmp_path / "x.gif"), "--speed", "0"])
    assert not (tmp_path / "x.gif").exists()
