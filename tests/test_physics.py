"""The MuJoCo referee: the robot MuJoCo reads, the Bekker soil force, and model vs simulation."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import quad

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError, SimulationError
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import get_soil
from gaitbounce.physics.ground import BekkerGround, lowest_surface_point
from gaitbounce.physics.mjcf import build_mujoco, mujoco_qpos
from gaitbounce.physics.report import compare, read_simulation, read_simulation_records
from gaitbounce.physics.simulate import SimulationSettings, simulate
from gaitbounce.viewer.motion import recorded_motion

MJ_ARGS = dict(timestep_s=2.5e-4, friction=0.6, contact_timeconst_s=0.002, servo_kp=300, servo_kv=1)
SAMPLE_S = 1.0 / 50.0  # one sensor sample of the model (50 Hz)


# ------------------------------------------------------------------ the robot MuJoCo reads
@pytest.mark.parametrize("heavy", [False, True])
def test_mujoco_mass_and_com_equal_pinocchio_to_1e_12(urdf_maker, tmp_path, heavy):
    """MuJoCo parses the URDF itself: its mass and whole-body COM are an independent check."""
    if heavy:
        dims = dict(urdf_maker.DIMENSIONS, body_mass=1.3, forearm_mass=0.07, tip_mass=0.04)
        path = tmp_path / "heavy.urdf"
        path.write_text(urdf_maker.urdf_text(dims))
        robot = Robot.from_urdf(path)
        assert robot.params.total_mass_kg == pytest.approx(1.3 + 2 * (0.01 + 0.04 + 0.07 + 0.04))
    else:
        robot = Robot.default()
    mj = build_mujoco(robot, soft=False, **MJ_ARGS)
    model = mj.model
    assert model.body_subtreemass[mj.body_id] == pytest.approx(
        pin.computeTotalMass(robot.model), abs=1e-12
    )
    data, pdata = mujoco.MjData(model), robot.model.createData()
    rng = np.random.default_rng(5)
    for _ in range(20):
        quat = rng.normal(size=4)
        base = np.r_[rng.normal(size=3) * 0.2, quat / np.linalg.norm(quat)]
        full = robot.full_configuration(rng.uniform(-1.5, 1.5, 3), base)
        data.qpos[:] = mujoco_qpos(mj, full)
        mujoco.mj_forward(model, data)
        com = pin.centerOfMass(robot.model, pdata, full)
        np.testing.assert_allclose(data.subtree_com[mj.body_id], com, atol=1e-12)


def test_the_fingertip_geometry_matches_pinocchio(robot):
    mj = build_mujoco(robot, soft=True, **MJ_ARGS)
    data, pdata = mujoco.MjData(mj.model), robot.model.createData()
    geom = robot.collision_model
    gdata = geom.createData()
    cylinder = geom.getGeometryId("left_fingertip_link_0")
    full = robot.full_configuration(np.array([0.4, -0.7, 1.1]))
    data.qpos[:] = mujoco_qpos(mj, full)
    mujoco.mj_forward(mj.model, data)
    pin.forwardKinematics(robot.model, pdata, full)
    pin.updateGeometryPlacements(robot.model, pdata, geom, gdata)
    g = mj.tip_geoms[0]
    np.testing.assert_allclose(data.geom_xpos[g], gdata.oMg[cylinder].translation, atol=1e-12)
    axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
    assert abs(axis @ gdata.oMg[cylinder].rotation[:, 2]) == pytest.approx(1.0, abs=1e-12)
    assert mj.model.geom_size[g][0] == pytest.approx(robot.tip_radius_m)
    assert mj.model.geom_size[g][1] == pytest.approx(0.5 * robot.params.tip_width_m)


# ------------------------------------------------------------------ the Bekker soil force
SOIL = "dry_sand_lll"
RHO, HALF, WIDTH, SURFACE = 0.0125, 0.010, 0.020, -0.0375
AXLE_ALONG_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # local z -> x


def _ground(rebound=0.01, y_max=0.1, cell=5e-4):
    return BekkerGround(
        get_soil(SOIL), WIDTH, SURFACE, RHO, HALF, (-0.1, 0.1), (-0.1, y_max), cell, rebound,
        0.0, 1e-3,
    )  # fmt: skip


def _k(soil):
    return soil.k_c / WIDTH + soil.k_phi


def test_lowest_surface_point_of_a_tilted_cylinder_is_on_its_surface_and_lowest():
    rng = np.random.default_rng(3)
    centre = np.array([0.01, -0.02, 0.05])
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        xy = centre[:2] + rng.uniform(-0.012, 0.012, 2)
        z, normal = lowest_surface_point(*xy, centre, axis, RHO, HALF)
        if not math.isfinite(z):
            continue
        q = np.array([*xy, z]) - centre
        along = q @ axis
        radial = np.linalg.norm(q - along * axis)
        on_side = abs(radial - RHO) < 1e-12 and abs(along) <= HALF + 1e-12
        on_cap = abs(abs(along) - HALF) < 1e-12 and radial <= RHO + 1e-12
        assert on_side or on_cap
        assert normal[2] < 0  # it faces down
        # brute force: no point of the solid on that vertical line is lower
        for t in np.linspace(z - 0.03, z - 1e-7, 200):
            p = np.array([*xy, t]) - centre
            inside = abs(p @ axis) <= HALF and np.linalg.norm(p - (p @ axis) * axis) <= RHO
            assert not inside


@pytest.mark.parametrize("depth", [0.001, 0.003, 0.008])
def test_a_tip_pressed_into_fresh_soil_carries_the_bekker_pressure_integral(depth):
    """Static: p = k z^n over the whole chord, b * integral k z(y)^n dy (both halves)."""
    soil = get_soil(SOIL)
    centre = np.array([0.0, 0.0, SURFACE + RHO - depth])
    tip = _ground().force(centre, AXLE_ALONG_X, np.zeros(3), np.zeros(3), update=False)
    half_chord = math.sqrt(RHO**2 - (RHO - depth) ** 2)
    exact = (
        2.0 * HALF * quad(lambda y: _k(soil) * (depth - RHO + math.sqrt(RHO**2 - y**2)) ** soil.n,
                          -half_chord, half_chord)[0]
    )  # fmt: skip
    assert tip.force_n[2] == pytest.approx(exact, rel=5e-3)
    assert abs(tip.force_n[1]) < 1e-9 * exact  # symmetric: no net push along y
    assert tip.patch_m2 == pytest.approx(2 * half_chord * 2 * HALF, rel=0.05)
    assert tip.depth_m == pytest.approx(depth, abs=1e-15)


@pytest.mark.parametrize("rebound", [0.002, 0.01])
def test_a_tip_dragged_at_constant_depth_loads_its_leading_half_as_bekker_says(rebound):
    """Front half: W = b int_0^a k z^n dy and Bekker's compaction resistance b k z0^(n+1)/(n+1);
    plus the trailing strip still within the rebound: b k z0^n (2/3) sqrt(2 rho e z0)."""
    soil = get_soil(SOIL)
    depth = 0.003
    ground = _ground(rebound, y_max=0.2)
    centre = np.array([0.0, 0.0, SURFACE + RHO - depth])
    for step in np.arange(0.0, 0.03, 1e-4):
        tip = ground.force(centre + [0.0, step, 0.0], AXLE_ALONG_X, np.zeros(3), np.zeros(3))
    k, n = _k(soil), soil.n
    half_chord = math.sqrt(RHO**2 - (RHO - depth) ** 2)
    front = 2 * HALF * quad(lambda y: k * (depth - RHO + math.sqrt(RHO**2 - y**2)) ** n,
                            0.0, half_chord)[0]  # fmt: skip
    trailing = 2 * HALF * k * depth**n * (2.0 / 3.0) * math.sqrt(2 * RHO * rebound * depth)
    assert tip.force_n[2] == pytest.approx(front + trailing, rel=0.015)
    compaction = 2 * HALF * k * depth ** (n + 1) / (n + 1)
    assert -tip.force_n[1] == pytest.approx(compaction, rel=0.03)  # resists the forward motion
    # Eq. 1's small-sinkage form of the same front half (Bekker's formula inverted)
    bekker = (3 - n) / 3 * 2 * HALF * k * math.sqrt(2 * RHO) * depth ** ((2 * n + 1) / 2)
    assert front == pytest.approx(bekker, rel=0.02)


def test_lifting_a_tip_in_its_rut_unloads_it_within_the_rebound():
    depth, rebound = 0.004, 0.05
    ground = _ground(rebound)
    centre = np.array([0.0, 0.0, SURFACE + RHO - depth])
    loaded = ground.force(centre, AXLE_ALONG_X, np.zeros(3), np.zeros(3)).force_n[2]
    forces = []
    for rise in (0.0, 0.25, 0.5, 1.0, 1.2):
        up = centre + [0.0, 0.0, rise * rebound * depth]
        forces.append(ground.force(up, AXLE_ALONG_X, np.zeros(3), np.zeros(3)).force_n[2])
    assert forces[0] == pytest.approx(loaded)  # back at the rut depth: the loading pressure
    assert loaded > forces[1] > forces[2] > forces[3] == forces[4] == 0.0
    # the bottom cell's pressure falls linearly, so the force falls by more than the rise ratio
    assert forces[2] < 0.5 * loaded


def test_shear_opposes_sliding_with_mohr_coulomb_strength():
    soil = get_soil(SOIL)
    depth = 0.003
    ground = _ground()
    centre = np.array([0.0, 0.0, SURFACE + RHO - depth])
    still = ground.force(centre, AXLE_ALONG_X, np.zeros(3), np.zeros(3), update=False)
    sliding = ground.force(centre, AXLE_ALONG_X, np.array([0.3, 0, 0]), np.zeros(3), update=False)
    # Sliding along the axle (x) every wetted point slides tangentially: the shear is
    # (c + sigma tan phi) over the wetted arc of the rim, sigma the pressure k z^n.
    theta = math.acos(1.0 - depth / RHO)
    k, n = _k(soil), soil.n
    pressure_area = (
        2
        * HALF
        * RHO
        * quad(lambda a: k * (depth - RHO * (1.0 - math.cos(a))) ** n, -theta, theta)[0]
    )
    wetted = 2 * HALF * RHO * 2 * theta
    strength = soil.cohesion_pa * wetted + math.tan(soil.friction_angle_rad) * pressure_area
    assert -sliding.force_n[0] == pytest.approx(strength, rel=0.01)
    assert sliding.force_n[2] == pytest.approx(still.force_n[2], rel=1e-9)


def test_the_ground_refuses_a_rigid_soil_and_a_tip_off_its_patch():
    with pytest.raises(SimulationError, match="rigid"):
        BekkerGround(get_soil("hard_floor"), WIDTH, SURFACE, RHO, HALF, (0, 1), (0, 1), 1e-3,
                     0.01, 0.0, 1e-3)  # fmt: skip
    centre = np.array([0.5, 0.0, SURFACE])
    with pytest.raises(SimulationError, match="left the simulated patch"):
        _ground().force(centre, AXLE_ALONG_X, np.zeros(3), np.zeros(3))


# ------------------------------------------------------------------ model vs simulation
@pytest.fixture(scope="module")
def rigid_runs(robot):
    settings = SimulationSettings(cycles=2)
    return {
        name: simulate(robot, Gait.preset(name, robot), get_soil("hard_floor"), settings)
        for name in ("swimming", "probe")
    }


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_rigid_ground_pitch_matches_the_model_within_0_2_deg_rms(rigid_runs, name):
    steady = compare(rigid_runs[name])["steady"]
    assert steady["pitch_rms_deg"] <= 0.2
    assert steady["pitch_peak_deg"] == pytest.approx(steady["model_pitch_peak_deg"], abs=0.3)
    assert steady["pitch_peak_deg"] > 10.0  # a real bounce, not two flat lines


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_rigid_ground_lift_off_and_touch_down_within_one_sample(rigid_runs, name):
    steady = compare(rigid_runs[name])["steady"]
    assert steady["events_model"] == steady["events_simulated"] == 2  # one contact phase
    assert steady["event_lag_max_ms"] <= 1000.0 * SAMPLE_S
    assert steady["contact_fraction"] == pytest.approx(steady["model_contact_fraction"], abs=0.01)


def test_the_swimming_gait_advances_but_less_than_eq6_on_rigid_ground(rigid_runs):
    sim = rigid_runs["swimming"]
    per_cycle = compare(sim)["per_cycle"]
    assert per_cycle[1]["advance_mm"] > 30.0
    assert per_cycle[1]["advance_mm"] < 1000.0 * sim.model_distance_m  # the body slips
    assert abs(compare(rigid_runs["probe"])["steady"]["advance_mm"]) < 5.0  # a probe stays put
    assert compare(sim)["steady"]["lateral_drift_mm"] == pytest.approx(0.0, abs=0.1)  # symmetric


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_the_tip_force_on_rigid_ground_is_eq2_with_the_levers_of_the_pitched_body(rigid_runs, name):
    """Eq. 2's moment balance about the back edge, with lever arms measured in the world."""
    sim, robot = rigid_runs[name], Robot.default()
    p = robot.params
    rows = (sim.cycle_index == 1) & sim.model.contact & sim.tip_contact[:, 0]
    com = robot.center_of_mass(sim.target_rad)
    tip, b = sim.model.contact_point_m, sim.pitch_rad

    def lever(point):  # horizontal distance from the back edge in the world
        rel_y, rel_z = point[:, 1] + p.body_length_m, point[:, 2] + p.body_radius_m
        return rel_y * np.cos(b) - rel_z * np.sin(b)

    mg = p.total_mass_kg * p.gravity_m_s2
    pitched = 0.5 * mg * lever(com) / lever(tip)
    assert np.all(np.isfinite(sim.tip_force_n))  # every record's force was read after mj_step2
    mean_force = sim.tip_force_n[rows].mean()  # both tips, averaged over the chatter
    assert mean_force == pytest.approx(pitched[rows].mean(), rel=0.02)
    assert mean_force < 0.97 * sim.model.load_n[rows].mean()  # Eq. 2 as printed is higher


@pytest.fixture(scope="module")
def soil_run(robot):
    return simulate(
        robot, Gait.preset("swimming", robot), get_soil(SOIL), SimulationSettings(cycles=2)
    )


def test_on_dry_sand_the_simulation_is_pinned_against_the_model(soil_run):
    """Measured with the defaults (docs/physics.md): pitch RMS 0.81 deg, peaks 10.4 vs 11.4 deg,
    the tip sinks 17.4 mm against Eq. 1's 12.1 mm (the tip's axis is tilted 35-65 deg in the
    stroke, so it cuts in on its rim rather than rolling on its width); held to +-15 %."""
    steady = compare(soil_run)["steady"]
    assert steady["pitch_rms_deg"] == pytest.approx(0.81, rel=0.15)
    assert steady["pitch_peak_deg"] == pytest.approx(10.4, rel=0.05)
    assert steady["model_pitch_peak_deg"] == pytest.approx(11.40, abs=0.01)
    assert steady["tip_depth_max_mm"] == pytest.approx(17.4, rel=0.15)
    assert steady["model_sinkage_max_mm"] == pytest.approx(12.06, abs=0.01)
    assert steady["events_model"] == steady["events_simulated"] == 2
    assert steady["event_lag_max_ms"] <= 1000.0 * SAMPLE_S


# ------------------------------------------------------------------ settings, files, CLI
@pytest.mark.parametrize(
    "values",
    [
        {"cycles": 0},
        {"cycles": 2.5},
        {"timestep_s": 0.01},
        {"record_rate_hz": 1e6},
        {"friction": float("nan")},
        {"friction": 2.5},
        {"soil_rebound": 0.0},
        {"contact": "edge"},
        {"servo_kp": True},
        {"unknown": 1},
    ],
)
def test_bad_simulation_settings_are_refused(values):
    with pytest.raises(ConfigError):
        SimulationSettings.from_mapping(values)


def test_simulate_refuses_a_bad_out_before_simulating(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("x")
    assert main(["simulate", "swimming", "--cycles", "50", "--out", str(target)]) == 1
    assert "is not a folder" in capsys.readouterr().err  # at once, not after 50 cycles


def test_an_interrupted_write_leaves_no_summary_claiming_the_folder(robot, tmp_path, monkeypatch):
    """The JSON is removed first and written last: a folder with one is one complete run."""
    from gaitbounce.physics import report

    settings = SimulationSettings(cycles=1)
    sim = simulate(robot, Gait.preset("probe", robot), get_soil("hard_floor"), settings)
    report.write_simulation(sim, tmp_path, robot)
    assert (tmp_path / "simulation.json").is_file()

    def interrupted(*_args):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "plot_simulation", interrupted)
    with pytest.raises(KeyboardInterrupt):
        report.write_simulation(sim, tmp_path, robot)
    assert not (tmp_path / "simulation.json").exists()
    with pytest.raises(SimulationError):
        read_simulation(tmp_path)


def test_a_motionless_gait_is_refused(robot):
    with pytest.raises(SimulationError, match="does not move"):
        simulate(robot, Gait([0] * 27, name="still"), get_soil("hard_floor"))


def test_simulate_command_writes_reproducible_files(tmp_path, capsys):
    outputs = []
    for run in ("a", "b"):
        out = tmp_path / run
        code = main(["simulate", "probe", "--cycles", "1", "--out", str(out), "--no-progress"])
        assert code == 0
        outputs.append({f: (out / f).read_bytes() for f in ("simulation.csv", "simulation.json")})
        assert (out / "simulation.png").stat().st_size > 10_000
    assert outputs[0] == outputs[1]  # same inputs, same bytes
    printed = capsys.readouterr().out
    assert "RMS difference" in printed and "Eq. 6" in printed
    summary = json.loads(outputs[0]["simulation.json"])
    assert summary["steady"]["pitch_rms_deg"] <= 0.2
    records = read_simulation_records(tmp_path / "a" / "simulation.csv")
    assert len(records["time_s"]) == summary["records"]
    assert records["pitch_deg"].max() == pytest.approx(
        summary["steady"]["pitch_peak_deg"], abs=1e-5
    )


@pytest.fixture(scope="module")
def probe_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("probe")
    assert main(["simulate", "probe", "--cycles", "1", "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def probe_csv(probe_run):
    return (probe_run / "simulation.csv").read_text()


def test_a_simulated_run_replays_where_mujoco_put_the_robot(robot, probe_run, tmp_path):
    run = read_simulation(probe_run)
    r = run["records"]
    assert run["gait"].name == "probe" and run["soil"].rigid
    base = np.stack([r[f"base_{k}"] for k in ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")], 1)
    joints = np.stack(
        [r[f"{s}_{j}_rad"] for s in ("left", "right") for j in ("roll", "pitch", "elbow")], 1
    )
    motion = recorded_motion(
        robot, run["gait"], run["soil"], r["time_s"], base, joints, r["left_contact"] > 0.5,
        np.radians(r["pitch_deg"]), r["left_depth_mm"] / 1000,
    )  # fmt: skip
    geom, data = robot.collision_model, robot.model.createData()
    gdata = geom.createData()
    cylinder = geom.getGeometryId("left_fingertip_link_0")
    shape = geom.geometryObjects[cylinder].geometry
    body = robot.model.getJointId("root_joint")
    for k in range(0, len(r["time_s"]), 97):
        pin.forwardKinematics(robot.model, data, motion.configurations[k])
        pin.updateGeometryPlacements(robot.model, data, geom, gdata)
        rotation = data.oMi[body].rotation
        assert math.degrees(math.atan2(rotation[2, 1], rotation[1, 1])) == pytest.approx(
            r["pitch_deg"][k], abs=1e-5
        )
        placed = gdata.oMg[cylinder]
        local = placed.rotation.T @ (motion.tip_world_m[k] - placed.translation)
        on_cap = abs(abs(local[2]) - shape.halfLength) < 1e-6
        on_side = abs(math.hypot(local[0], local[1]) - shape.radius) < 1e-6
        assert on_cap or on_side  # the drawn contact point is on the placed fingertip
        if r["left_contact"][k]:
            # In contact it is on the floor, up to the rise rho (1 - cos B) of the body frame's
            # lowest rim point once the body is pitched by B (another rim point touches then).
            rise = robot.tip_radius_m * (1 - math.cos(math.radians(r["pitch_deg"][k])))
            height = motion.tip_world_m[k, 2] + robot.params.body_radius_m
            assert -1e-4 <= height <= rise + 1e-4
    html = tmp_path / "replay.html"
    assert main(["view", str(probe_run), "--html", str(html)]) == 0
    assert html.stat().st_size > 100_000


def test_a_replay_refuses_another_robot_a_mixed_folder_and_a_tampered_genome(
    probe_run, tmp_path, urdf_maker, capsys
):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(probe_run, folder)
    urdf = tmp_path / "long.urdf"
    urdf.write_text(urdf_maker.urdf_text(dict(urdf_maker.DIMENSIONS, forearm_length=0.09)))
    html = str(tmp_path / "x.html")
    assert main(["view", str(folder), "--urdf", str(urdf), "--html", html]) == 1
    assert "simulated with another robot" in capsys.readouterr().err
    summary = json.loads((folder / "simulation.json").read_text())
    (folder / "simulation.json").write_text(json.dumps({**summary, "records": 5}))
    assert main(["view", str(folder), "--html", html]) == 1
    assert "not of the same run" in capsys.readouterr().err
    summary["gait"]["genome"] = [0, 160] + [0] * 25  # shoulder pitch beyond its 135 deg limit
    (folder / "simulation.json").write_text(json.dumps(summary))
    assert main(["view", str(folder), "--html", html]) == 1
    assert "limit" in capsys.readouterr().err


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda lines: [lines[0].replace("pitch_deg", "pitch")] + lines[1:], "header"),
        (lambda lines: lines[:2], "fewer than two"),
        (
            lambda lines: (
                lines[:1] + [lines[1].replace(lines[1].split(",")[2], "nan", 1)] + lines[2:]
            ),
            "not finite",
        ),
        (lambda lines: lines[:1] + [lines[2], lines[1]] + lines[3:], "do not increase"),
        (lambda lines: lines[:1] + [lines[1] + ",1"] + lines[2:], "malformed"),
        (
            lambda lines: (
                lines[:1] + [lines[1].replace(lines[1].split(",")[2], "1e300", 1)] + lines[2:]
            ),
            "beyond",
        ),
    ],
)
def test_a_tampered_simulation_file_is_refused(tmp_path, probe_csv, edit, message):
    path = tmp_path / "simulation.csv"
    path.write_text("\n".join(edit(probe_csv.splitlines())) + "\n")
    with pytest.raises(SimulationError, match=message):
        read_simulation_records(path)
