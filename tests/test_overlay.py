"""The viewer labels what it shows (`gaitbounce.viewer.overlay`): gait, soil, time and bounce
angle, one line per gait, in the exported HTML and in the live page, read back from headless
Chromium's DOM after the page's scripts ran (issue 18, item 9)."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from gaitbounce.commands.viewing import DEFAULT_VIEW_SOIL
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import get_soil
from gaitbounce.viewer.html import export_html
from gaitbounce.viewer.motion import gait_motion
from gaitbounce.viewer.overlay import OVERLAY_ID, overlay_line, overlay_page, overlay_text

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (CI installs it)"
)
CLAY = "North Gower clayey loam 46%"


@pytest.fixture(scope="module")
def motions(robot):
    soil = get_soil(DEFAULT_VIEW_SOIL)
    return [
        gait_motion(robot, Gait.preset(name), soil, offset_m=(0.35 * i, 0.0, 0.0))
        for i, name in enumerate(("swimming", "probe"))
    ]


def _chromium(url: str, *flags: str) -> subprocess.CompletedProcess:
    profile = tempfile.mkdtemp(prefix="gaitbounce-chromium-")
    try:
        return subprocess.run(
            [
                CHROMIUM,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--disable-quic",
                f"--user-data-dir={profile}",
                "--window-size=800,600",
                *flags,
                url,
            ],
            capture_output=True,
            text=True,
            timeout=90,
        )
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def _overlay_in_dom(url: str, budget_ms: int = 3000) -> str | None:
    """The overlay box's text once Chromium has run the page's scripts (None: no box)."""
    dom = _chromium(url, f"--virtual-time-budget={budget_ms}", "--dump-dom").stdout
    match = re.search(rf'<pre id="{OVERLAY_ID}"[^>]*>(.*?)</pre>', dom, re.S)
    return None if match is None else match.group(1).replace("&amp;", "&")


# ------------------------------------------------------------------------- the lines
def test_the_line_names_gait_and_soil_and_gives_time_and_bounce(motions):
    swimming = motions[0]
    assert overlay_line(swimming, 0) == f"swimming on {CLAY}: t = 0.00 s, B = +0.00 deg"
    peak = int(np.argmax(swimming.bounce_rad))
    line = overlay_line(swimming, peak)
    # the peak `view` prints in its summary, to one decimal: 13.6 deg
    value = float(re.search(r"B = \+(\d+\.\d\d) deg$", line).group(1))
    assert round(value, 1) == 13.6
    assert f"t = {swimming.time_s[peak]:.2f} s" in line
    assert overlay_text(motions, 0.0).splitlines() == [
        f"swimming on {CLAY}: t = 0.00 s, B = +0.00 deg",
        f"probe on {CLAY}: t = 0.00 s, B = +0.00 deg",
    ]


def test_the_live_page_wraps_the_viewer_before_it_connects():
    page = "<script>var viewer = 1;\n try { viewer.connect(); } catch (e) {}</script></body>"
    out = overlay_page(page)
    assert out.index(f'<pre id="{OVERLAY_ID}"') < out.index("viewer.connect()")
    assert out.index("var viewer") < out.index("viewer.handle_command = function")


# ------------------------------------------------------------------------- in Chromium
@needs_chromium
def test_exported_html_shows_each_gaits_line_at_the_frame_shown(robot, motions, tmp_path):
    html = export_html(robot, motions, tmp_path / "compare.html")
    rate = motions[0].sample_rate_hz  # the animation's frame rate (speed 1)
    for seconds in (1.0, 2.5):
        text = _overlay_in_dom(f"{html.resolve().as_uri()}#t={seconds}")
        frames = [min(math.floor(seconds * rate + 1e-3), len(m.time_s) - 1) for m in motions]
        assert text == "\n".join(overlay_line(m, k) for m, k in zip(motions, frames, strict=True))
    assert text.splitlines()[1].startswith(f"probe on {CLAY}: t = 1.83 s")  # its last frame
    # and the box is drawn: near-white over the sky at the top left, sky beside it
    shot = tmp_path / "shot.png"
    _chromium(f"{html.resolve().as_uri()}#t=1.0", "--virtual-time-budget=3000",
              f"--screenshot={shot}")  # fmt: skip
    from PIL import Image

    image = np.asarray(Image.open(shot).convert("RGB")).astype(float) / 255.0
    assert np.median(image[14:40, 14:300, 0]) > 0.85  # the box behind the text (sky: 0.53)
    assert np.median(image[14:40, 620:700, 0]) < 0.7  # the sky beside it


@needs_chromium
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals and /proc (Linux)")
def test_live_page_shows_the_line_of_a_frame_played(motions):
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "gaitbounce", "view", "swimming", "--speed", "0.5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            match = re.search(r"meshcat viewer: (http://127\.0\.0\.1:\d+/static/)", line)
            url = match.group(1) if match else None
            assert line or proc.poll() is None, proc.stderr.read()
        assert url is not None
        swimming = motions[0]
        lines = {overlay_line(swimming, k) for k in range(len(swimming.time_s))}
        for _ in range(3):  # a busy machine may dump the page before the first message
            text = _overlay_in_dom(url, budget_ms=5000)
            if text:
                break
        assert text in lines, text
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)


def test_side_by_side_gaits_carry_their_names_above_them_and_a_lone_gait_does_not(robot, motions):
    import meshcat
    import umsgpack

    from gaitbounce.viewer.html import RecordingWindow
    from gaitbounce.viewer.scene import GaitScene

    def labels(shown) -> dict[str, tuple[str, list[float]]]:
        window = RecordingWindow()
        GaitScene(robot, shown, meshcat.Visualizer(window=window))
        found, where = {}, {}
        for blob in window.commands():
            command = umsgpack.unpackb(blob)
            if not command["path"].endswith("/label"):
                continue
            if command["type"] == "set_object":
                (texture,) = command["object"]["textures"]
                assert texture["type"] == "_text"
                found[command["path"]] = texture["text"]
            elif command["type"] == "set_transform":
                where[command["path"]] = list(command["matrix"][12:15])
        return {path: (text, where[path]) for path, text in found.items()}

    pair = labels(motions)
    assert sorted(text for text, _ in pair.values()) == ["probe", "swimming"]
    for text, (x, y, z) in pair.values():
        offset = 0.35 if text == "probe" else 0.0  # above its own robot, mid-body, 9 cm up
        assert (x, y, z) == pytest.approx((offset, -0.5 * robot.params.body_length_m, 0.09))
    assert labels(motions[:1]) == {}
