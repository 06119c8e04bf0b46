"""The viewer's animated GIF export: a side view of each gait, with the overlay, for slides.

`export_gif()` draws each gait as the robot is seen from its left side (y forward to the right,
z up; the world frame of `gaitbounce.viewer.motion`): the body's outline pitched by the bounce
B, the left arm (shoulder, elbow, fingertip; the right arm hides behind it), the ground z = -r
in the soil's colour, the fingertip's contact-point path (red in contact, blue in the air) and
the overlay line of `gaitbounce.viewer.overlay` (gait, soil, t, B) above each panel. Several
gaits (`--compare`) are panels side by side, each at its own sample of the same gait time, as
in the live view. Drawn with matplotlib's Agg backend and written by Pillow: no display, no
browser, no network; the same motions give the same bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import ViewerError
from gaitbounce.files import write_or_raise
from gaitbounce.viewer.motion import GaitMotion
from gaitbounce.viewer.overlay import overlay_line
from gaitbounce.viewer.scene import AIR_COLOR, CONTACT_COLOR, check_speed, soil_color

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = ["GIF_FPS", "PANEL_SIZE_PX", "export_gif", "gif_frame_plan"]

GIF_FPS = 25.0
"""Frames per second aimed at (browsers slow GIF frames shorter than 20 ms to 100 ms)."""

PANEL_SIZE_PX = (480, 320)
"""Width and height of one gait's panel, px."""

_DPI = 80
BODY_COLOR = "#e07b1f"
ARM_COLOR = "#2a4db5"
_ARM_FRAMES = ("left_shoulder", "left_elbow", "left_fingertip")


def gif_frame_plan(motions: Sequence[GaitMotion], speed: float = 1.0) -> tuple[np.ndarray, int]:
    """The gait times drawn (s) and the delay between frames (ms, a multiple of 10).

    One cycle of the longest gait is drawn, every `step`-th sample, `step` the whole number
    that brings the frame rate closest to `GIF_FPS` at playback `speed` (every sample when it
    is slower); the delay makes the GIF play at `speed` x real time, to the 10 ms a GIF can
    state (at least 20 ms).
    """
    check_speed(speed)
    rate = max(m.sample_rate_hz for m in motions)
    samples = round(max(m.duration_s for m in motions) * rate) + 1  # as `GaitScene.play`
    step = max(round(rate * speed / GIF_FPS), 1)
    times = np.arange(0, samples, step) / rate
    delay_ms = max(round(100.0 * step / (rate * speed)) * 10, 20)
    return times, int(delay_ms)


def _side_points(robot: Robot, configuration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (y, z) of the body's side outline and of the left shoulder, elbow and fingertip, m.

    The outline is the body's y in [-l, 0], z in [-r, r] placed by the configuration's
    free-flyer (pitched by B, or the simulated pose of a replayed run).
    """
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, configuration)
    pin.updateFramePlacements(model, data)
    p = robot.params
    r, length = p.body_radius_m, p.body_length_m
    corners = np.array([[0.0, -length, -r], [0.0, 0.0, -r], [0.0, 0.0, r], [0.0, -length, r]])
    base = data.oMi[model.getJointId("root_joint")]
    outline = corners @ base.rotation.T + base.translation
    ids = [model.getFrameId(name) for name in _ARM_FRAMES]
    arm = np.array([data.oMf[i].translation for i in ids])
    return outline[:, 1:3], arm[:, 1:3]


def _render_frames(robot: Robot, motions: Sequence[GaitMotion], times: np.ndarray) -> list:
    """One RGB Pillow image per time: the panels side by side."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon
    from PIL import Image

    width, height = PANEL_SIZE_PX
    fig = Figure(figsize=(width * len(motions) / _DPI, height / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)  # no pyplot: no global figure state, no display
    axes = np.atleast_1d(fig.subplots(1, len(motions)))
    p = robot.params
    poses = [[_side_points(robot, c) for c in m.configurations] for m in motions]
    artists = []
    for ax, motion in zip(axes, motions, strict=True):
        tips = motion.tip_world_m[:, 1:3] * 1000.0
        ground = (motion.offset_m[2] - p.body_radius_m) * 1000.0
        y0 = motion.offset_m[1] * 1000.0
        ax.set_xlim(y0 - 260.0, y0 + 120.0)
        ax.set_ylim(ground - 40.0, ground + 170.0)
        ax.set_aspect("equal")
        ax.axhspan(ground - 60.0, ground, color=soil_color(motion.soil), zorder=0)
        ax.axhline(ground, color="0.3", lw=0.8, zorder=1)
        colours = np.where(motion.contact[:, None], CONTACT_COLOR, AIR_COLOR)
        ax.scatter(tips[:, 0], tips[:, 1], s=3, c=colours, zorder=2)
        body = Polygon(np.zeros((4, 2)), closed=True, color=BODY_COLOR, zorder=3)
        ax.add_patch(body)
        (arm,) = ax.plot([], [], "-o", color=ARM_COLOR, lw=3, ms=4, zorder=4)
        (tip,) = ax.plot([], [], "o", ms=7, zorder=5)
        label = ax.set_title("", fontsize=9, family="monospace")
        ax.set_xlabel("y, forward (mm)", fontsize=8)
        ax.set_ylabel("z, up (mm)", fontsize=8)
        ax.tick_params(labelsize=7)
        artists.append((body, arm, tip, label))
    fig.tight_layout()
    images = []
    for t in times:
        for index, motion in enumerate(motions):
            k = motion.frame_at(float(t))
            body, arm, tip, label = artists[index]
            outline, points = poses[index][k]
            body.set_xy(outline * 1000.0)
            points = points * 1000.0
            arm.set_data(points[:, 0], points[:, 1])
            contact = motion.tip_world_m[k, 1:3] * 1000.0
            tip.set_data([contact[0]], [contact[1]])
            tip.set_color(CONTACT_COLOR if motion.contact[k] else AIR_COLOR)
            label.set_text(overlay_line(motion, k))
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()))
    return images


def export_gif(
    robot: Robot,
    motions: Sequence[GaitMotion],
    path: str | Path,
    speed: float = 1.0,
) -> Path:
    """Write an animated GIF of one cycle of the gaits (side view, overlay), looping forever.

    Args:
        robot: the robot.
        motions: the gaits (`gait_motion`, or `recorded_motion` for a simulated run).
        path: the GIF file to write (atomically: temporary file + `os.replace`).
        speed: playback speed, > 0 (1 = real time).

    Returns:
        The written path.

    Raises:
        ViewerError: no motion, a bad speed, or the file cannot be written.

    """
    if not motions:
        raise ViewerError("nothing to show: give at least one gait")
    times, delay_ms = gif_frame_plan(motions, speed)
    images = _render_frames(robot, motions, times)
    palette = [image.quantize(colors=128, method=2, dither=0) for image in images]

    def write(handle) -> None:
        palette[0].save(
            handle,
            format="GIF",
            save_all=True,
            append_images=palette[1:],
            duration=delay_ms,
            loop=0,
            disposal=1,
            optimize=False,
        )

    return write_or_raise(path, write, ViewerError)
