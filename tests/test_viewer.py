"""The meshcat viewer: body pitch, scene content, HTML export, a headless browser, the server."""

from __future__ import annotations

import base64
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from gaitbounce.collision.cull import cull_genomes
from gaitbounce.collision.exact import collides_exact
from gaitbounce.errors import ViewerError
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import get_soil, load_soils
from gaitbounce.viewer.html import export_html
from gaitbounce.viewer.motion import base_poses, gait_motion, pitch_transform
from gaitbounce.viewer.scene import COMPARE_SPACING_M, culled_poses, soil_color
from tests.procfs import listening_sockets

pytestmark = pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated")

SOIL = "north_gower_clayey_loam"
# A random genome (seed 1 of `random_genomes`) whose vias 2 and 3 the exact agent culls: the
# upper arms meet under the body at shoulder roll 79 and 54 deg.
COLLIDING = [49, 5, 91, 15, 2, 2, 15, 14, 12, -10, 15, 9, 14, -3, 5, 11, -6, 10, 0, 0, 0, -5,
             10, -14, -11, -10, -1]  # fmt: skip
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
BODY_RGB = (0.85, 0.45, 0.1)  # the URDF's body colour (orange)
ARM_RGB = (0.2, 0.35, 0.75)  # the URDF's arm colour (blue)


@pytest.fixture(scope="module")
def swimming(robot):
    return gait_motion(robot, Gait.preset("swimming", robot), get_soil(SOIL))


@pytest.fixture(scope="module")
def swimming_html(robot, swimming, tmp_path_factory):
    return export_html(robot, [swimming], tmp_path_factory.mktemp("html") / "swimming.html")


def _commands(html: str) -> list[dict]:
    import umsgpack

    block = html.split("var gaitbounceCommands = [", 1)[1].split("];", 1)[0]
    return [
        umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'"([A-Za-z0-9+/=]+)"', block)
    ]


# ----------------------------------------------------------------------------- pitch
def test_pitch_keeps_the_back_contact_fixed_and_lifts_the_front(robot):
    r, length = robot.params.body_radius_m, robot.params.body_length_m
    b = math.radians(12.0)
    transform = pitch_transform(np.array([b]), r, length)[0]
    back = transform @ np.array([0.0, -length, -r, 1.0])
    front = transform @ np.array([0.0, 0.0, -r, 1.0])
    np.testing.assert_allclose(back[:3], [0.0, -length, -r], atol=1e-15)
    # the front bottom edge swings on a circle of radius l about the back contact
    np.testing.assert_allclose(
        front[:3], [0.0, -length + length * math.cos(b), -r + length * math.sin(b)], atol=1e-15
    )
    assert front[2] > -r


def test_base_poses_place_pinocchio_body_where_the_pitch_transform_says(robot):
    p = robot.params
    bounce = np.radians([0.0, 5.0, 13.6])
    poses = base_poses(bounce, p.body_radius_m, p.body_length_m, offset_m=(0.3, 0.0, 0.0))
    expected = pitch_transform(bounce, p.body_radius_m, p.body_length_m)
    data = robot.model.createData()
    for pose, want in zip(poses, expected, strict=True):
        pin.forwardKinematics(robot.model, data, robot.full_configuration(np.zeros(3), base=pose))
        placement = data.oMi[robot.model.getJointId("root_joint")]
        np.testing.assert_allclose(placement.rotation, want[:3, :3], atol=1e-12)
        np.testing.assert_allclose(placement.translation, want[:3, 3] + [0.3, 0, 0], atol=1e-12)


def test_pitched_fingertip_rests_sunk_by_its_sinkage_in_the_soil(robot, swimming):
    # Geometric Eq. 4: B = atan((d - s) / (l + y)) leaves the tip s cos B below z = -r.
    m, r = swimming, robot.params.body_radius_m
    lifted = m.contact & (m.bounce_rad > 1e-6)
    assert lifted.sum() > 50
    np.testing.assert_allclose(
        m.tip_world_m[lifted, 2],
        -r - m.sinkage_m[lifted] * np.cos(m.bounce_rad[lifted]),
        atol=1e-12,
    )
    # ... and the viewer's world tip lies on the surface of the fingertip's collision cylinder
    # where Pinocchio places it in the pitched configuration.
    geom = robot.collision_model
    geom_data, data = geom.createData(), robot.model.createData()
    cylinder = geom.getGeometryId("left_fingertip_link_0")
    shape = geom.geometryObjects[cylinder].geometry
    for k in (0, int(np.argmax(m.bounce_rad)), len(m.time_s) - 1):
        pin.forwardKinematics(robot.model, data, m.configurations[k])
        pin.updateGeometryPlacements(robot.model, data, geom, geom_data)
        placed = geom_data.oMg[cylinder]
        local = placed.rotation.T @ (m.tip_world_m[k] - placed.translation)
        assert abs(local[2]) == pytest.approx(shape.halfLength, abs=1e-12)  # on a cap ...
        assert math.hypot(local[0], local[1]) == pytest.approx(shape.radius, abs=1e-12)  # rim
    assert math.degrees(m.bounce_rad.max()) == pytest.approx(13.6, abs=0.1)


def test_ground_colour_tells_soil_families_apart():
    soils = load_soils()
    snow, loam = soil_color(soils["snow_us"]), soil_color(soils[SOIL])
    assert min(snow) > 0.9 > max(loam)
    assert soil_color(soils["hard_floor"]) == (0.55, 0.55, 0.55)
    sand = soil_color(soils["dry_sand_lll"])
    assert sand[0] > sand[2] + 0.2  # tan: more red than blue


# ----------------------------------------------------------------------------- HTML export
def test_html_is_self_contained_and_loads_nothing_from_the_network(swimming_html):
    html = swimming_html.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and "new MeshCat.Viewer(" in html
    urls = set(re.findall(r"(?:https?|wss?|ftp)://[^\s\"'<>)]*", html))
    # the only URLs are XML namespace names inside three.js (never fetched) and the websocket
    # template of meshcat's Viewer.connect(), which the page does not call
    assert {u for u in urls if not u.startswith("http://www.w3.org/")} == {"ws://${location.host}`"}
    page_script = html.rsplit("<script>", 1)[1]
    assert "new MeshCat.Viewer(" in page_script and ".connect(" not in page_script
    assert not re.search(r"<(?:script|link|img|iframe)[^>]+(?:src|href)\s*=", html)
    assert os.stat(swimming_html).st_mode & 0o444 == 0o444


def test_html_animation_has_one_keyframe_per_sample_for_every_link(robot, swimming, swimming_html):
    commands = _commands(swimming_html.read_text(encoding="utf-8"))
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    assert animations[0]["options"]["repetitions"] == math.inf
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    n = len(swimming.time_s)
    visuals = [o.name for o in robot.visual_model.geometryObjects]
    for name in visuals:
        clip = clips[f"/meshcat/gaitbounce/0_swimming/robot/visuals/{name}"]
        # a closed cycle of N = round(T f) intervals: N / T frames per second, within 1 % of f
        assert clip["fps"] == swimming.sample_rate_hz == pytest.approx(50.0, rel=0.01)
        tracks = {t["name"]: t for t in clip["tracks"]}
        assert [k["time"] for k in tracks[".position"]["keys"]] == list(range(n))
    # the body's keyframes carry the pitch: at the peak the body cylinder (axis along y, i.e.
    # its URDF placement Rx(90 deg)) is turned by Rx(B) more
    body = {
        t["name"]: t for t in clips["/meshcat/gaitbounce/0_swimming/robot/visuals/body_0"]["tracks"]
    }
    k = int(np.argmax(swimming.bounce_rad))
    placement = robot.visual_model.geometryObjects[0].placement.rotation
    np.testing.assert_allclose(
        np.abs(placement), np.abs(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0)), atol=1e-9
    )
    half = (np.sign(placement[2, 1]) * np.pi / 2 + swimming.bounce_rad[k]) / 2
    np.testing.assert_allclose(
        body[".quaternion"]["keys"][k]["value"], [math.sin(half), 0, 0, math.cos(half)], atol=1e-9
    )
    # the contact disc is shown (scale 1) exactly on the contact samples
    disc = {t["name"]: t for t in clips["/meshcat/gaitbounce/0_swimming/contact/left"]["tracks"]}
    scales = np.array([key["value"][0] for key in disc[".scale"]["keys"]])
    np.testing.assert_array_equal(scales == 1.0, swimming.contact)


def test_html_draws_ground_in_soil_colour_and_the_fingertip_path(swimming, swimming_html):
    commands = _commands(swimming_html.read_text(encoding="utf-8"))
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    ground = objects["/meshcat/gaitbounce/0_swimming/ground"]
    rgb = soil_color(swimming.soil)
    want = (int(rgb[0] * 255) << 16) + (int(rgb[1] * 255) << 8) + int(rgb[2] * 255)
    assert ground["materials"][0]["color"] == want
    path = objects["/meshcat/gaitbounce/0_swimming/path/left/line"]
    position = path["geometries"][0]["data"]["attributes"]["position"]
    points = np.frombuffer(position["array"].data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(points, swimming.tip_world_m, atol=1e-7)  # float32 on the wire
    colors = path["geometries"][0]["data"]["attributes"]["color"]
    red = np.frombuffer(colors["array"].data, dtype=np.float32).reshape(-1, 3)[:, 0] > 0.5
    np.testing.assert_array_equal(red, swimming.contact)  # contact red, air blue
    phases = [p for p in objects if "/phases/left/" in p]
    # One contact phase: touch-down at the first contact sample, lift-off after the last one.
    contact = np.flatnonzero(swimming.contact)
    assert np.all(np.diff(contact) == 1)
    expected = [f"liftoff_{contact[-1] + 1}", f"touchdown_{contact[0]}"]
    assert sorted(p.rsplit("/", 1)[1] for p in phases) == expected


def test_compare_puts_gaits_side_by_side(robot, tmp_path):
    soil = get_soil(SOIL)
    motions = [
        gait_motion(robot, Gait.preset(name, robot), soil, offset_m=(i * COMPARE_SPACING_M, 0, 0))
        for i, name in enumerate(("swimming", "probe"))
    ]
    commands = _commands(export_html(robot, motions, tmp_path / "both.html").read_text())
    grounds = [
        c["matrix"][12]
        for c in commands
        if c["type"] == "set_transform" and c["path"].endswith("/ground")
    ]
    assert grounds == pytest.approx([0.0, COMPARE_SPACING_M])


def test_show_culling_draws_a_ghost_at_each_culled_via_with_red_colliding_links(robot, tmp_path):
    gait = Gait(np.array(COLLIDING), name="colliding")
    culled = cull_genomes(robot, gait.genome, "exact")
    poses = culled_poses(robot, culled)
    assert [via for via, _, _ in poses] == [2, 3]
    for _, pose, links in poses:
        assert collides_exact(robot, np.radians(pose.astype(float)))
        # the arms cross under the body: both upper arms touch, and contacts come in mirror pairs
        assert {"left_upper_arm", "right_upper_arm"} <= links and "body" not in links
        assert {name.replace("left_", "right_") for name in links if name.startswith("left_")} == {
            name for name in links if name.startswith("right_")
        }
    motion = gait_motion(robot, gait, get_soil(SOIL), cull_agents="exact")
    np.testing.assert_array_equal(motion.cull.genomes, culled.genomes)
    commands = _commands(export_html(robot, [motion], tmp_path / "c.html").read_text())
    ghost = {
        c["path"].rsplit("/", 1)[1]: c["object"]["materials"][0]
        for c in commands
        if c["type"] == "set_object" and "/culled/via2/visuals/" in c["path"]
    }
    red = {name for name, material in ghost.items() if material["color"] == 0xFF0000}
    assert red == {f"{link}_0" for link in poses[0][2]}
    assert all(m["opacity"] < 0.5 for name, m in ghost.items() if name not in red)  # ghosted
    assert "body_0" not in ghost and "left_shoulder_0" in ghost


def test_export_rejects_a_bad_speed(robot, swimming, tmp_path):
    with pytest.raises(ViewerError, match="speed"):
        export_html(robot, [swimming], tmp_path / "x.html", speed=0.0)


def test_view_cli_writes_html_and_plot_cli_writes_three_figures(tmp_path, capsys):
    from PIL import Image

    from gaitbounce.cli import main

    assert main(["view", "probe", "--html", str(tmp_path / "probe.html"), "--speed", "2"]) == 0
    assert "probe on North Gower clayey loam 46%" in capsys.readouterr().out
    assert "var gaitbounceSpeed = 2.0;" in (tmp_path / "probe.html").read_text()
    soils = "snow_sweden,north_gower_clayey_loam"
    assert main(["plot", "swimming", "--soils", soils, "--out", str(tmp_path)]) == 0
    for kind in ("bounce", "spectra", "tip_path"):
        image = Image.open(tmp_path / f"swimming_{kind}.png")
        assert image.size == (840, 480)  # 7 x 4 in at 120 dpi
        assert np.asarray(image.convert("L")).std() > 5  # something is drawn
    assert main(["view", "swimming", "--soil", "no_such_soil", "--once"]) == 1
    assert "unknown soil 'no_such_soil'" in capsys.readouterr().err


def _phases_by_rotation(contact: np.ndarray) -> int:
    """Contact phases of a cycle, counted on the cycle rotated to start out of contact."""
    if contact.all():
        return 1
    start = int(np.argmin(contact))  # a sample out of contact
    ring = np.roll(contact, -start)
    return sum(1 for k in range(1, len(ring)) if ring[k] and not ring[k - 1])


def test_view_summary_counts_a_phase_across_the_cycle_end_once_and_prints_the_cycle(
    robot, tmp_path, capsys
):
    from gaitbounce.cli import main
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import random_genomes

    box = ((-0.100, -0.060), (0.030, 0.080), (-0.047, -0.041))  # the start box before format 3
    genome = random_genomes(robot, 60, np.random.default_rng(7), region_m=box)[8]
    soil = get_soil("north_gower_clayey_loam")
    motion = gait_motion(robot, Gait(genome), soil)
    c = motion.contact
    assert c[0] and c[-1] and not c.all()  # in contact across the end of the cycle
    assert motion.contact_phases == _phases_by_rotation(c) == 2
    assert np.count_nonzero(np.diff(c.astype(int)) == 1) + 1 == 3  # counted twice before
    traj = Evaluator(robot, [soil, soil]).evaluate_gait(Gait(genome)).trajectory
    assert motion.cycle_s == traj.duration_s[0] > motion.duration_s
    path = tmp_path / "gait.json"
    Gait(genome, name="wrap").to_json(path)
    assert main(["view", str(path), "--html", str(tmp_path / "w.html")]) == 0
    line = capsys.readouterr().out.splitlines()[1]
    assert line.startswith(f"wrap on {soil.name}: {traj.duration_s[0]:.2f} s per cycle, ")
    assert ", 2 contact phase(s), " in line
    opened = gait_motion(robot, Gait(genome), soil, settings=_open_settings())
    assert not opened.closed
    ring = opened.contact
    expected = int(ring[0]) + sum(1 for k in range(1, len(ring)) if ring[k] and not ring[k - 1])
    assert opened.contact_phases == expected  # an open via list is not a ring


def _open_settings():
    from gaitbounce.model.evaluator import EvaluatorSettings

    return EvaluatorSettings(cycle="open")


# ----------------------------------------------------------------------------- browser
def _screenshot(url: str, out: Path) -> np.ndarray:
    """Render `url` in headless Chromium (SwiftShader WebGL) and return the RGB picture (0..1)."""
    from PIL import Image

    profile = tempfile.mkdtemp(prefix="gaitbounce-chromium-")
    try:
        subprocess.run(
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
                "--virtual-time-budget=3000",
                "--window-size=800,600",
                f"--screenshot={out}",
                url,
            ],
            check=True,
            capture_output=True,
            timeout=90,
        )
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return np.asarray(Image.open(out).convert("RGB")).astype(float) / 255.0


def _like(image: np.ndarray, rgb: tuple[float, float, float]) -> np.ndarray:
    """Pixels of a Phong-lit surface of colour rgb: same chromaticity, any brightness."""
    norm = image / np.maximum(image.sum(axis=-1, keepdims=True), 1e-6)
    want = np.asarray(rgb) / sum(rgb)
    return (np.abs(norm - want).max(axis=-1) < 0.06) & (image.max(axis=-1) > 0.25)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (CI installs it)")
def test_browser_draws_the_robot_and_the_stroke_moves_it(swimming_html, tmp_path):
    page = swimming_html.resolve().as_uri()
    air = _screenshot(f"{page}#t=0.3", tmp_path / "air.png")
    stroke = _screenshot(f"{page}#t=1.8", tmp_path / "stroke.png")
    assert air.shape == (600, 800, 3)
    for image in (air, stroke):
        body, arms = _like(image, BODY_RGB), _like(image, ARM_RGB)
        # the camera aims at the body's middle: orange fills the centre of the picture
        assert body[250:330, 360:460].mean() > 0.5
        assert body.mean() > 0.03 and arms.mean() > 0.005
    # the arms have moved and the body has pitched between the two instants
    changed = np.abs(air - stroke).max(axis=-1) > 0.1
    assert changed.mean() > 0.01
    rows = np.nonzero(_like(stroke, BODY_RGB))[0].min(), np.nonzero(_like(air, BODY_RGB))[0].min()
    assert rows[0] < rows[1]  # the pitched front reaches higher in the picture


# ----------------------------------------------------------------------------- server


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
def test_view_once_serves_on_loopback_and_leaves_no_server_behind(swimming):
    out = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "view", "swimming", "--once", "--speed", "20"]
        + ["--wait", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    match = re.search(
        r"meshcat viewer: (http://127\.0\.0\.1:\d+/static/)\s+\(server pid (\d+)", out.stdout
    )
    assert match, out.stdout
    assert f"played {len(swimming.time_s)} frames" in out.stdout  # one cycle, every sample
    assert _gone(int(match.group(2)))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
def test_ctrl_c_stops_the_viewer_and_its_server():
    proc = subprocess.Popen(
        [sys.executable, "-m", "gaitbounce", "view", "probe"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        match = None
        deadline = time.monotonic() + 40
        while match is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            match = re.search(r"meshcat viewer: (\S+) +\(server pid (\d+)", line)
            assert line or proc.poll() is None, proc.stderr.read()
        assert match is not None
        url, pid = match.group(1), int(match.group(2))
        # both sockets (ZMQ commands, HTTP/websocket page) listen on 127.0.0.1 only
        assert {address for address, _ in listening_sockets(pid)} == {"0100007F"}
        assert url.startswith("http://127.0.0.1:")
        time.sleep(0.5)  # mid-loop
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert _gone(pid)
    finally:
        if proc.poll() is None:  # a failed check: stop it the clean way first
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        proc.communicate()
