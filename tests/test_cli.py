"""The command line as a user meets it (`gaitbounce.cli`, `gaitbounce.commands`): one-line usage
errors with "did you mean", each numeric flag's real minimum, `--debug`, `-v` and `-q` anywhere,
the sensor rate and joint speed as flags, one soil named `--soils` everywhere, `--config` paths
read from the file's folder, a missing gait file called "not found"."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gaitbounce.cli import build_parser, configure_logging, main, verbosity_of
from gaitbounce.commands.viewing import DEFAULT_VIEW_SOIL
from gaitbounce.evolution.config import resolve_config
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot, default_urdf_path
from gaitbounce.model.soils import default_soils, get_soil
from gaitbounce.viewer.motion import gait_motion


def _usage_error(capsys, argv: list[str]) -> str:
    """The one line a usage error prints (the exit code must be 2 and stdout empty)."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


# ------------------------------------------------------------------------- one-line usage errors
def test_a_usage_error_is_one_line_in_a_real_process_with_the_help_to_read():
    done = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "evolve", "--population", "-3", "--out", "x"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr == (
        "error: argument --population: expected an integer in 4..100000, got -3; "
        "see `gaitbounce evolve --help`\n"
    )


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["evaluate"], "error: the following arguments are required: GAIT; see `gaitbounce "
         "evaluate --help`"),
        (["sweep", "s.toml", "--workers", "0", "--out", "o"], "error: argument --workers: "
         "expected an integer >= 1, got 0; see `gaitbounce sweep --help`"),
        (["--bogus", "robot"], "error: unrecognized argument --bogus; see `gaitbounce --help`"),
    ],
)  # fmt: skip
def test_usage_errors_print_one_line_and_no_usage_block(capsys, argv, line):
    assert _usage_error(capsys, argv) == line


# ------------------------------------------------------------------------- did you mean
@pytest.mark.parametrize(
    ("argv", "start"),
    [
        (["evaluat", "swimming"], "error: unknown command 'evaluat' (did you mean 'evaluate'?); "
         "the commands are robot, soils, evaluate, check,"),
        (["evolve", "--objective", "discrimnability"], "error: argument --objective: invalid "
         "choice 'discrimnability' (did you mean 'discriminability'?); choose from "
         "discriminability, distance,"),
        (["classify", "swimming", "--classifier", "svn"], "error: argument --classifier: invalid "
         "choice 'svn' (did you mean 'svm'?); choose from paper, svm, knn"),
        (["evaluate", "swimming", "--soilz", "x"], "error: unrecognized arguments --soilz x "
         "(did you mean '--soils'?); see `gaitbounce evaluate --help`"),
        (["evaluate", "swimming", "--cycle", "clsed"], "error: argument --cycle: invalid choice "
         "'clsed' (did you mean 'closed'?); choose from closed, open; see"),
    ],
)  # fmt: skip
def test_a_misspelt_command_choice_or_option_gets_did_you_mean(capsys, argv, start):
    assert _usage_error(capsys, argv).startswith(start)


def test_a_misspelt_soil_preset_or_config_key_gets_did_you_mean(capsys, tmp_path):
    assert main(["evaluate", "swimming", "--soils", "dry_snd_lll,lete_sand"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("error: unknown soil 'dry_snd_lll' (did you mean 'dry_sand_lll'?);")
    assert len(err) == 1
    assert main(["evaluate", "swiming"]) == 1
    assert capsys.readouterr().err == (
        "error: no gait file or preset 'swiming' (did you mean 'swimming'?) found; presets: "
        "swimming, probe\n"
    )
    config = tmp_path / "c.toml"
    config.write_text("[ga]\nmutaton_step_deg = 3\n")
    assert main(["evolve", "--config", str(config), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.startswith(
        "error: unknown ga setting 'mutaton_step_deg' (did you mean 'mutation_step_deg'?); "
        "valid: population, elite,"
    )
    assert "['" not in err and "\"'" not in err


# ------------------------------------------------------------------------- numeric minimums
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evolve", "--population", "-3"], "argument --population: expected an integer in "
         "4..100000, got -3"),
        (["reproduce", "--out", "o", "--population", "2"], "argument --population: expected an "
         "integer in 4..100000, got 2"),
        (["evolve", "--max-evaluations", "-1"], "argument --max-evaluations: expected an integer "
         ">= 1, got -1"),
        (["evolve", "--stall", "-1"], "argument --stall: expected an integer >= 1, got -1"),
        (["evolve", "--checkpoint-every", "-2"], "argument --checkpoint-every: expected an "
         "integer >= 1, got -2"),
        (["cull-stats", "--seed", "-1"], "argument --seed: expected an integer >= 0, got -1"),
        (["cull-stats", "--n", "-5"], "argument --n: expected an integer >= 1, got -5"),
        (["check", "swimming", "--step-deg", "0"], "argument --step-deg: expected a number in "
         "(0, 15] deg, got 0"),
        (["classify", "swimming", "--trials", "1"], "argument --trials: expected an integer "
         ">= 2, got 1"),
        (["classify", "swimming", "--seed", "-1"], "argument --seed: expected an integer >= 0, "
         "got -1"),
        (["classify", "swimming", "--cycles", "101"], "argument --cycles: expected an integer in "
         "1..100, got 101"),
        (["classify", "swimming", "--noise-deg", "-1"], "argument --noise-deg: expected a number "
         "in [0, 10000] deg, got -1"),
        (["classify", "swimming", "--jitter-ms", "-0.5"], "argument --jitter-ms: expected a "
         "number in [0, 1000] ms, got -0.5"),
        (["simulate", "swimming", "--out", "o", "--speed", "0"], "argument --joint-speed/--speed: "
         "expected a number in (0, 10] rad/s, got 0"),
        (["simulate", "swimming", "--out", "o", "--friction", "-1"], "argument --friction: "
         "expected a number in [0, 2], got -1"),
        (["view", "swimming", "--speed", "0"], "argument --speed: expected a number in (0, 100], "
         "got 0"),
        (["evaluate", "swimming", "--rate-hz", "0"], "argument --rate-hz: expected a number in "
         "(0, 10000] Hz, got 0"),
        (["plot", "swimming", "--out", "o", "--joint-speed", "11"], "argument --joint-speed: "
         "expected a number in (0, 10] rad/s, got 11"),
    ],
)  # fmt: skip
def test_every_numeric_flag_states_its_real_range(capsys, argv, message):
    line = _usage_error(capsys, argv)
    assert line.startswith(f"error: {message}; see `gaitbounce {argv[0]} --help`"), line


# ------------------------------------------------------------------------- --debug, not found
@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback_before_or_after_the_command(capsys, where):
    argv = ["evaluate", "missing.json"]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):")
    assert "gaitbounce.errors.GaitError" in err
    assert err.splitlines()[-1] == (
        "error: gait file 'missing.json' not found; a GAIT is a gait JSON file or a preset: "
        "swimming, probe"
    )
    assert main(["evaluate", "missing.json"]) == 1
    assert "Traceback" not in capsys.readouterr().err


def test_a_missing_gait_file_is_not_found_and_a_folder_is_no_gait(capsys, tmp_path):
    assert main(["check", str(tmp_path / "runs" / "best_gait.json")]) == 1
    assert capsys.readouterr().err == (
        f"error: gait file '{tmp_path / 'runs' / 'best_gait.json'}' not found; a GAIT is a gait "
        "JSON file or a preset: swimming, probe\n"
    )
    assert main(["evaluate", str(tmp_path)]) == 1
    assert capsys.readouterr().err == (
        f"error: '{tmp_path}' is a folder, not a gait JSON file; presets: swimming, probe\n"
    )


# ------------------------------------------------------------------------- -v / -q anywhere
@pytest.fixture
def loudness_restored():
    """The gaitbounce loggers back at the default level (warnings) after the test."""
    yield
    configure_logging(0)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["soils"], 0),
        (["-v", "soils"], 1),
        (["soils", "-v"], 1),
        (["soils", "--verbose"], 1),
        (["-v", "soils", "-v"], 2),  # counted together: -vv
        (["soils", "-vv"], 2),
        (["-vv", "soils", "-v"], 3),
        (["-q", "soils"], -1),
        (["soils", "-q"], -1),
        (["soils", "--quiet"], -1),
    ],
)
def test_verbose_and_quiet_count_before_and_after_the_command(argv, expected):
    parser = build_parser()
    assert verbosity_of(parser, parser.parse_args(argv)) == expected


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["-q", "-v", "soils"], "error: argument -v/--verbose: not allowed with argument "
         "-q/--quiet; see `gaitbounce --help`"),
        (["soils", "-q", "-v"], "error: argument -v/--verbose: not allowed with argument "
         "-q/--quiet; see `gaitbounce soils --help`"),
        (["-q", "soils", "-v"], "error: argument -q/--quiet: not allowed with argument "
         "-v/--verbose; see `gaitbounce soils --help`"),
        (["-v", "soils", "-q"], "error: argument -q/--quiet: not allowed with argument "
         "-v/--verbose; see `gaitbounce soils --help`"),
    ],
)  # fmt: skip
def test_quiet_and_verbose_together_are_a_usage_error_wherever_given(capsys, argv, line):
    assert _usage_error(capsys, argv) == line


def test_verbose_after_the_command_logs_each_generation_and_quiet_hides_the_bar(
    capsys, tmp_path, loudness_restored
):
    small = ["--population", "4", "--generations", "2", "--checkpoint-every", "2"]
    argv = ["evolve", "--out", str(tmp_path / "loud"), *small, "--no-figures", "--no-progress"]
    assert main([*argv, "-vv"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("INFO gaitbounce.evolution.runner: run in ")
    debug = [line.split(": ")[1].split(" ")[1] for line in lines if line.startswith("DEBUG")]
    assert debug == ["0", "1", "2"]  # every generation, as `gaitbounce -vv evolve ...`
    checkpoints = [line for line in lines if "checkpoint of generation" in line]
    assert [c.split("generation ")[1].split(" ")[0] for c in checkpoints] == ["0", "2"]
    quiet = ["evolve", "--out", str(tmp_path / "quiet"), *small, "--no-figures", "-q"]
    assert main(quiet) == 0  # no --no-progress: -q alone hides the bar
    out, err = capsys.readouterr()
    assert err == "" and "best gait: discriminability" in out


# ------------------------------------------------------------------------- --rate-hz, --joint-speed
def test_evaluate_runs_at_the_rate_and_joint_speed_given(capsys, robot):
    settings = EvaluatorSettings(sample_rate_hz=200.0, joint_speed_rad_s=2.0)
    expected = Evaluator(robot, default_soils(), settings).evaluate_gait(Gait.preset("swimming"))
    at_50 = Evaluator(robot, default_soils()).evaluate_gait(Gait.preset("swimming"))
    samples = int(expected.trajectory.lengths[0])
    assert samples != int(at_50.trajectory.lengths[0])
    assert main(["evaluate", "swimming", "--rate-hz", "200", "--joint-speed", "2"]) == 0
    out = capsys.readouterr().out
    duration = float(expected.trajectory.duration_s[0])
    assert math.isclose(duration, float(at_50.trajectory.duration_s[0]) / 2.0)
    assert f"({'closed cycle (default)'}, {duration:.2f} s at 2 rad/s, {samples} samples at " \
        "200 Hz)" in out  # fmt: skip
    disc = expected.row(0)["discriminability"]
    assert f"discriminability (Eq. 5)  {disc:.4e} rad^2" in out
    assert f"{at_50.row(0)['discriminability']:.4e}" != f"{disc:.4e}"
    assert main(["evaluate", "swimming", "--rate-hz", "200", "--joint-speed", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)  # --json says the same, unrounded
    assert doc["sample_rate_hz"] == 200.0 and doc["joint_speed_rad_s"] == 2.0
    assert doc["samples"] == samples and doc["duration_s"] == duration
    assert doc["objectives"]["discriminability_rad2"] == disc


@pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated")  # meshcat
def test_classify_and_view_take_the_rate(capsys, tmp_path, robot):
    out = tmp_path / "c"
    argv = ["classify", "swimming", "--trials", "3", "--rate-hz", "100", "--out", str(out)]
    assert main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["sample_rate_hz"] == 100.0 and report["joint_speed_rad_s"] == 1.0
    capsys.readouterr()
    html = tmp_path / "v.html"
    assert main(["view", "swimming", "--rate-hz", "25", "--html", str(html)]) == 0
    soil = get_soil(DEFAULT_VIEW_SOIL)
    settings = EvaluatorSettings(sample_rate_hz=25.0)
    frames = len(gait_motion(robot, Gait.preset("swimming"), soil, settings=settings).time_s)
    at_50 = len(gait_motion(robot, Gait.preset("swimming"), soil).time_s)
    assert abs(frames - at_50 / 2) <= 1  # half the rate, half the frames
    assert f", {frames} frames," in capsys.readouterr().out


def test_evolve_rate_flag_changes_only_that_key_of_the_config_files_evaluator_table(
    capsys, tmp_path, monkeypatch
):
    (tmp_path / "cfg").mkdir()
    shutil.copy(default_urdf_path(), tmp_path / "cfg" / "robot.urdf")
    (tmp_path / "cfg" / "run.toml").write_text(
        'urdf = "robot.urdf"\n[evaluator]\ncontact = "point"\nsample_rate_hz = 40.0\n'
    )
    monkeypatch.chdir(tmp_path)  # from here, "robot.urdf" names no file: cfg/robot.urdf does
    argv = ["evolve", "--config", "cfg/run.toml", "--rate-hz", "25", "--out", "run"]
    small = ["--population", "4", "--generations", "0", "--no-progress", "--no-figures"]
    assert main([*argv, *small]) == 0, capsys.readouterr().err
    settings = json.loads((tmp_path / "run" / "config.json").read_text())["settings"]
    assert settings["evaluator"]["sample_rate_hz"] == 25.0
    assert settings["evaluator"]["contact"] == "point"
    assert settings["urdf"] == str(tmp_path / "cfg" / "robot.urdf")
    assert main(["evolve", "--resume", "run", "--rate-hz", "30"]) == 1
    assert capsys.readouterr().err.endswith("may change); drop --rate-hz\n")


# ------------------------------------------------------------------------- --config paths
def test_config_paths_are_read_from_the_files_folder(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copy(default_urdf_path(), folder / "robot.urdf")
    (folder / "soils.toml").write_text("")
    (folder / "run.toml").write_text(
        'urdf = "robot.urdf"\nsoil_file = "soils.toml"\nsoils = ["lete_sand"]\n'
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = resolve_config(Path("../study/run.toml"))
    assert config.urdf == str(folder / "robot.urdf")
    assert config.soil_file == str(folder / "soils.toml")
    # flags are the user's own paths: from the current folder, as typed
    flagged = resolve_config(Path("../study/run.toml"), {"urdf": "mine.urdf"})
    assert flagged.urdf == "mine.urdf"
    absolute = tmp_path / "abs.toml"
    absolute.write_text(f'urdf = "{folder / "robot.urdf"}"\n')
    assert resolve_config(absolute).urdf == str(folder / "robot.urdf")
    assert Robot.from_urdf(config.urdf).params.total_mass_kg > 0


# ------------------------------------------------------------------------- one soil: --soils
def test_view_and_simulate_name_their_soil_with_soils_and_keep_soil(capsys, tmp_path):
    parser = build_parser()
    for flag in ("--soils", "--soil"):
        args = parser.parse_args(["simulate", "swimming", flag, "lete_sand", "--out", "o"])
        assert args.soil == "lete_sand"
        args = parser.parse_args(["view", "swimming", flag, "lete_sand"])
        assert args.soil == "lete_sand"
    html = str(tmp_path / "v.html")
    assert main(["view", "swimming", "--soils", "dry_sand_lll", "--html", html]) == 0
    assert "swimming on Dry sand (LLL): " in capsys.readouterr().out
    assert main(["view", "swimming", "--soils", "dry_sand_lll,lete_sand", "--html", html]) == 1
    assert capsys.readouterr().err == (
        "error: this command shows one soil; --soils names 2 (dry_sand_lll, lete_sand): pick one\n"
    )
    # a name that holds a comma is still one soil
    assert main(["view", "swimming", "--soils", "Snow (U.S., Harrison)", "--html", html]) == 0
    assert "swimming on Snow (U.S., Harrison): " in capsys.readouterr().out
    out = str(tmp_path / "sim")
    assert main(["simulate", "swimming", "--soils", "hard_floor,lete_sand", "--out", out]) == 1
    assert "this command shows one soil; --soils names 2" in capsys.readouterr().err


# ------------------------------------------------------------------------- each point, as a process
def _gaitbounce(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """`python -m gaitbounce ARGV` in a real process, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_as_processes_usage_errors_did_you_mean_debug_and_not_found(tmp_path):
    done = _gaitbounce("evaluat", "swimming")
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("error: unknown command 'evaluat' (did you mean 'evaluate'?);")
    assert done.stderr.count("\n") == 1
    done = _gaitbounce("evaluate", str(tmp_path / "missing.json"), "--debug")
    assert done.returncode == 1
    assert done.stderr.startswith("Traceback (most recent call last):")
    assert done.stderr.splitlines()[-1] == (
        f"error: gait file '{tmp_path / 'missing.json'}' not found; a GAIT is a gait JSON file "
        "or a preset: swimming, probe"
    )
    config = tmp_path / "c.toml"
    config.write_text("[ga]\nmutaton_step_deg = 3\n")
    done = _gaitbounce("evolve", "--config", str(config), "--out", str(tmp_path / "o"))
    assert done.returncode == 1 and done.stderr.count("\n") == 1
    assert done.stderr.startswith(
        "error: unknown ga setting 'mutaton_step_deg' (did you mean 'mutation_step_deg'?); valid:"
    )
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_as_processes_the_rate_flag_and_one_soil_named_soils(tmp_path):
    done = _gaitbounce("plot", "swimming", "--rate-hz", "100", "--out", str(tmp_path / "p"))
    assert done.returncode == 0, done.stderr
    settings = EvaluatorSettings(sample_rate_hz=100.0)
    evaluation = Evaluator(Robot.default(), default_soils(), settings)
    samples = int(evaluation.evaluate_gait(Gait.preset("swimming")).trajectory.lengths[0])
    assert samples > 300  # 3.39 s at 100 Hz, twice the 170 samples at 50 Hz
    assert done.stdout.splitlines()[0] == (
        f"gait: swimming  (closed cycle (default), {samples} samples at 100 Hz)"
    )
    assert len(list((tmp_path / "p").glob("swimming_*.png"))) == 3
    html = tmp_path / "v.html"
    done = _gaitbounce("view", "swimming", "--soils", "lete_sand", "--html", str(html))
    assert done.returncode == 0, done.stderr
    assert "swimming on LETE sand: " in done.stdout and html.stat().st_size > 0


def test_as_a_process_config_paths_are_read_from_the_files_folder(tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    shutil.copy(default_urdf_path(), study / "robot.urdf")
    (study / "run.toml").write_text('urdf = "robot.urdf"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    small = ["--population", "4", "--generations", "0", "--no-progress", "--no-figures"]
    done = _gaitbounce("evolve", "--config", "../study/run.toml", "--out", "run", *small,
                       cwd=elsewhere)  # fmt: skip
    assert done.returncode == 0, done.stderr
    settings = json.loads((elsewhere / "run" / "config.json").read_text())["settings"]
    assert settings["urdf"] == str(study / "robot.urdf")
