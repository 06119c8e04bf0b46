"""Tests for the soil library and Bekker's sinkage (Eq. 1)."""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.errors import GaitbounceError, SoilError
from gaitbounce.model.soils import (
    DEFAULT_SOIL_KEYS,
    MAX_SINKAGE_FRACTION,
    Soil,
    bekker_sinkage,
    default_soils,
    get_soil,
    load_soils,
    resolve_soils,
    sinkage_table,
    soils_for,
)

# Representative of the shipped robot: fingertip width b, diameter D, per-tip load W.
B_M = 0.020
D_M = 0.025
W_N = 1.8

GOOD_TOML = """
[[soil]]
key = "garden_loam"
name = "Garden loam"
n = 0.9
k_c_kN = 20.0
k_phi_kN = 1500.0
cohesion_kPa = 4.0
friction_angle_deg = 28
"""


def write(tmp_path: Path, text: str, name: str = "soils.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def toml_with(tmp_path: Path, line_old: str, line_new: str) -> Path:
    assert line_old in GOOD_TOML
    return write(tmp_path, GOOD_TOML.replace(line_old, line_new))


# --- Eq. 1 against hand arithmetic ----------------------------------------------------------


def test_dry_sand_sinkage_matches_the_hand_calculation():
    # Dry sand (LLL): n = 1.1, k_c = 990 N/m^2.1, k_phi = 1 528 430 N/m^3.1.
    # k_c + b k_phi = 990 + 0.02 * 1528430 = 31558.6; (3 - n) = 1.9; sqrt(D) = 0.1581139
    # 3W / (1.9 * 31558.6 * 0.1581139) = 5.4 / 9480.7 = 5.6958e-4
    # s = (5.6958e-4)^(2 / 3.2) = (5.6958e-4)^0.625 = 9.380e-3 m
    base = 3 * 1.8 / ((3 - 1.1) * (990.0 + 0.02 * 1528430.0) * math.sqrt(0.025))
    expected = math.pow(base, 2 / (2 * 1.1 + 1))
    s = bekker_sinkage(W_N, B_M, D_M, get_soil("dry_sand_lll"))
    assert s.shape == ()
    assert float(s) == pytest.approx(expected, rel=1e-12)
    assert float(s) == pytest.approx(9.380e-3, rel=1e-3)


def test_snow_sinkage_matches_the_hand_calculation():
    # Snow (U.S.): n = 1.6, k_c = 4370, k_phi = 196720.
    # k_c + b k_phi = 4370 + 3934.4 = 8304.4; 3W / (1.4 * 8304.4 * 0.1581139) = 2.9376e-3
    # s = (2.9376e-3)^(2 / 4.2) = 6.227e-2 m
    base = 3 * 1.8 / ((3 - 1.6) * (4370.0 + 0.02 * 196720.0) * math.sqrt(0.025))
    expected = math.pow(base, 2 / 4.2)
    s = float(bekker_sinkage(W_N, B_M, D_M, get_soil("snow_us")))
    assert s == pytest.approx(expected, rel=1e-12)
    assert s == pytest.approx(6.227e-2, rel=1e-3)


def test_loam_sinkage_matches_the_hand_calculation():
    # Grenville loam: n = 1.01, k_c = 60, k_phi = 5 880 000.
    # k_c + b k_phi = 60 + 117600 = 117660; 3W / (1.99 * 117660 * 0.1581139) = 1.4586e-4
    # s = (1.4586e-4)^(2 / 3.02) = 2.881e-3 m
    base = 3 * 1.8 / ((3 - 1.01) * (60.0 + 0.02 * 5880000.0) * math.sqrt(0.025))
    expected = math.pow(base, 2 / 3.02)
    s = float(bekker_sinkage(W_N, B_M, D_M, get_soil("grenville_loam")))
    assert s == pytest.approx(expected, rel=1e-12)
    assert s == pytest.approx(2.881e-3, rel=1e-3)


def test_sinkage_scales_as_the_load_to_the_power_two_over_two_n_plus_one():
    soil = get_soil("sandy_loam_lll_15")  # n = 0.7: s ~ W^(2 / 2.4)
    s1, s2 = bekker_sinkage([1.0, 2.0], B_M, D_M, soil)
    assert s2 / s1 == pytest.approx(2.0 ** (2 / 2.4), rel=1e-12)


def test_sinkage_grows_with_load():
    loads = np.linspace(0.0, 5.0, 51)
    for soil in default_soils(W_N, B_M, D_M):
        assert np.all(np.diff(bekker_sinkage(loads, B_M, D_M, soil)) > 0)


def test_sinkage_falls_with_stiffer_soil():
    soil = get_soil("dry_sand_lll")
    stiffer = dataclasses.replace(soil, k_phi=2 * soil.k_phi)
    assert float(bekker_sinkage(W_N, B_M, D_M, stiffer)) < float(
        bekker_sinkage(W_N, B_M, D_M, soil)
    )


def test_zero_load_gives_exactly_zero_sinkage_and_is_valid():
    sinkage, valid = sinkage_table([0.0, 0.0], B_M, D_M, load_soils().values())
    assert np.all(sinkage == 0.0)
    assert np.all(valid)


def test_hard_floor_never_sinks():
    floor = get_soil("hard_floor")
    assert floor.rigid
    sinkage, valid = sinkage_table(np.array([0.0, 1.8, 100.0]), B_M, D_M, [floor])
    assert np.array_equal(sinkage, np.zeros((1, 3)))
    assert np.all(valid)


def test_sinkage_broadcasts_over_any_load_shape():
    loads = np.full((4, 5, 2), W_N)
    s = bekker_sinkage(loads, B_M, D_M, get_soil("dry_sand_lll"))
    assert s.shape == (4, 5, 2)
    assert np.allclose(s, 9.380e-3, rtol=1e-3)


def test_sinkage_table_puts_soils_first_and_matches_single_soils():
    soils = default_soils(W_N, B_M, D_M)
    loads = np.random.default_rng(0).uniform(0.0, 4.0, (7, 11))
    table, valid = sinkage_table(loads, B_M, D_M, soils)
    assert table.shape == valid.shape == (6, 7, 11)
    for row, soil in zip(table, soils, strict=True):
        assert np.allclose(row, bekker_sinkage(loads, B_M, D_M, soil), rtol=1e-14, atol=0)


def test_validity_flags_sinkage_beyond_half_the_diameter():
    assert MAX_SINKAGE_FRACTION == 0.5
    soils = resolve_soils("snow_us,dry_sand_lll,grenville_loam")
    sinkage, valid = sinkage_table(W_N, B_M, D_M, soils)
    # snow 62 mm > 12.5 mm (invalid); dry sand 9.4 mm and loam 2.9 mm are below it.
    assert valid.tolist() == [False, True, True]
    assert np.array_equal(valid, sinkage <= 0.5 * D_M)


# --- the shipped library --------------------------------------------------------------------


def test_toml_values_are_converted_to_si_once_at_load():
    snow = get_soil("snow_us")
    assert snow.n == 1.6
    assert snow.k_c == 4370.0
    assert snow.k_phi == 196720.0
    assert snow.cohesion_pa == 1030.0
    assert snow.friction_angle_rad == pytest.approx(19.7 * math.pi / 180, rel=1e-15)
    assert get_soil("clayey_soil_thailand_55").k_c == 16030.0  # exact, not 16030.000000000002


def test_shipped_library_is_package_data():
    path = resources.files("gaitbounce") / "data" / "soils.toml"
    keys = [table["key"] for table in tomllib.loads(path.read_text(encoding="utf-8"))["soil"]]
    assert keys == list(load_soils())


def test_every_shipped_soil_validates():
    library = load_soils()
    assert len(library) == 22  # the 21 soils of Wong's Table 2.3 and the hard floor
    for key, soil in library.items():
        assert isinstance(soil, Soil)
        assert dataclasses.replace(soil) == soil  # re-running the validation passes
        if not soil.rigid:
            assert 0 < soil.n < 3 and soil.k_phi > 0 and soil.k_c >= 0, key
            # book, edition and table, then the table's own row
            assert soil.source.startswith(
                "J. Y. Wong, Theory of Ground Vehicles, 4th ed., Wiley, 2008, Table 2.3: "
            ), key
    assert [key for key, soil in library.items() if soil.rigid] == ["hard_floor"]


@pytest.mark.parametrize(
    ("key", "n", "k_c", "k_phi", "c", "phi_deg"),
    [
        ("sandy_loam_hanamoto_26", 0.3, 2790.0, 141110.0, 13790.0, 22.0),
        ("sandy_loam_hanamoto_32", 0.5, 770.0, 51910.0, 5170.0, 11.0),
    ],
)
def test_the_hanamoto_sandy_loams_hold_the_values_of_wongs_table(key, n, k_c, k_phi, c, phi_deg):
    # Table 2.3 quotes k_c in kN/m^(n+1), k_phi in kN/m^(n+2), c in kPa: stored in SI, x 1000.
    soil = load_soils()[key]
    assert (soil.n, soil.k_c, soil.k_phi, soil.cohesion_pa) == (n, k_c, k_phi, c)
    assert soil.friction_angle_rad == pytest.approx(math.radians(phi_deg), abs=1e-15)
    assert "Hanamoto" in soil.source


def test_default_soils_are_six_ordered_by_decreasing_sinkage_from_snow_to_loam():
    soils = default_soils(W_N, B_M, D_M)
    assert len(soils) == 6
    assert {soil.name for soil in soils} == {get_soil(key).name for key in DEFAULT_SOIL_KEYS}
    sinkage = [float(bekker_sinkage(W_N, B_M, D_M, soil)) for soil in soils]
    assert sinkage == sorted(sinkage, reverse=True)
    assert all(a > 1.4 * b for a, b in itertools.pairwise(sinkage))
    assert "snow" in soils[0].name.lower()
    assert "loam" in soils[-1].name.lower()


def test_default_soils_without_arguments_use_the_robot_fingertip():
    from gaitbounce.model.robot import Robot

    p = Robot.default().params
    expected = default_soils(p.total_mass_kg * 9.81 / 4, p.tip_width_m, p.tip_diameter_m)
    assert default_soils() == expected


def test_a_heavier_custom_robot_orders_the_default_soils_by_its_own_load(urdf_maker, tmp_path):
    # Grenville loam (n = 1.01) and Sandy loam LLL 15% (n = 0.7) swap places between about 50
    # and 100 N per fingertip: a 30 kg body puts ~76 N on each tip.
    from gaitbounce.model.robot import Robot

    dims = dict(urdf_maker.DIMENSIONS, body_mass=30.0)
    path = write(tmp_path, urdf_maker.urdf_text(dims), "heavy.urdf")
    heavy = Robot.from_urdf(path)
    p = heavy.params
    assert p.weight_n / 4 > 70.0
    ordered = soils_for(heavy)
    assert ordered == default_soils(p.weight_n / 4, p.tip_width_m, p.tip_diameter_m)
    shipped = soils_for(Robot.default())
    assert shipped == default_soils()
    assert [s.name for s in ordered] != [s.name for s in shipped]
    assert {s.name for s in ordered} == {s.name for s in shipped}
    sinkage = [float(bekker_sinkage(p.weight_n / 4, B_M, D_M, soil)) for soil in ordered]
    assert sinkage == sorted(sinkage, reverse=True)


def test_the_evaluate_command_lists_the_soils_of_the_given_robot(urdf_maker, tmp_path, capsys):
    # Every command resolves its soils with `soils_for`: `evaluate --urdf` lists the heavy order.
    from gaitbounce.cli import main
    from gaitbounce.model.robot import Robot

    path = write(
        tmp_path, urdf_maker.urdf_text(dict(urdf_maker.DIMENSIONS, body_mass=30.0)), "h.urdf"
    )
    assert main(["evaluate", "swimming", "--urdf", str(path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("soils: "))
    assert line == "soils: " + ", ".join(s.name for s in soils_for(Robot.from_urdf(path)))


def test_default_soils_reject_a_zero_load():
    with pytest.raises(GaitbounceError, match="load_n"):
        default_soils(0.0, B_M, D_M)


# --- looking soils up -----------------------------------------------------------------------


def test_soils_are_found_by_key_or_case_insensitive_name():
    assert get_soil("snow_us") is not None
    assert get_soil("  sNOW (u.s.) ") == get_soil("snow_us")
    assert get_soil("LETE SAND") == get_soil("lete_sand")


def test_comma_separated_keys_resolve_in_order():
    soils = resolve_soils(" snow_us, dry_sand_lll ,Grenville loam 24%")
    assert [soil.name for soil in soils] == ["Snow (U.S.)", "Dry sand (LLL)", "Grenville loam 24%"]
    assert resolve_soils(["lete_sand"]) == [get_soil("lete_sand")]


def test_unknown_soil_name_lists_the_valid_keys():
    with pytest.raises(SoilError, match=r"unknown soil 'mud'.*snow_us.*hard_floor"):
        get_soil("mud")
    with pytest.raises(SoilError, match="unknown soil 'mud'"):
        resolve_soils("snow_us,mud")


def test_a_soil_listed_twice_is_rejected():
    with pytest.raises(SoilError, match="listed twice"):
        resolve_soils("snow_us,Snow (U.S.)")


def test_an_empty_soil_list_is_rejected():
    with pytest.raises(SoilError, match="no soils given"):
        resolve_soils(" , ")


# --- user files -----------------------------------------------------------------------------


def test_user_toml_file_adds_its_soils(tmp_path):
    library = load_soils(write(tmp_path, GOOD_TOML))
    assert len(library) == len(load_soils()) + 1
    loam = library["garden_loam"]
    assert (loam.n, loam.k_c, loam.k_phi, loam.cohesion_pa) == (0.9, 20000.0, 1.5e6, 4000.0)
    assert loam.friction_angle_rad == pytest.approx(math.radians(28))
    assert loam.source == str(tmp_path / "soils.toml")
    assert get_soil("Garden Loam", library) == loam


def test_user_csv_file_adds_its_soils(tmp_path):
    text = (
        "# moduli in kN, cohesion in kPa, angle in degrees\n"
        "key,name,n,k_c_kN,k_phi_kN,cohesion_kPa,friction_angle_deg,source,rigid\n"
        "garden_loam,Garden loam,0.9,20.0,1500.0,4.0,28,my notebook,\n"
        "tiles,Kitchen tiles,,,,,,,true\n"
    )
    library = load_soils(write(tmp_path, text, "mine.csv"))
    loam = library["garden_loam"]
    assert (loam.n, loam.k_c, loam.k_phi, loam.cohesion_pa) == (0.9, 20000.0, 1.5e6, 4000.0)
    assert loam.source == "my notebook"
    assert library["tiles"].rigid
    assert float(bekker_sinkage(W_N, B_M, D_M, library["tiles"])) == 0.0


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("n", ["3", "3.5"])
def test_exponent_n_of_three_or_more_is_rejected(tmp_path, n):
    path = toml_with(tmp_path, "n = 0.9", f"n = {n}")
    with pytest.raises(SoilError, match=r"Garden loam.*\bn = .*0 < n < 3"):
        load_soils(path)


@pytest.mark.parametrize("n", ["0", "-0.5"])
def test_exponent_n_of_zero_or_less_is_rejected(tmp_path, n):
    with pytest.raises(SoilError, match=r"0 < n < 3"):
        load_soils(toml_with(tmp_path, "n = 0.9", f"n = {n}"))


def test_zero_k_phi_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"Garden loam.*k_phi = 0 N/m\^\(n\+2\).*> 0"):
        load_soils(toml_with(tmp_path, "k_phi_kN = 1500.0", "k_phi_kN = 0.0"))


def test_negative_k_c_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"k_c = -1000 N/m\^\(n\+1\).*>= 0"):
        load_soils(toml_with(tmp_path, "k_c_kN = 20.0", "k_c_kN = -1.0"))


def test_negative_k_phi_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="k_phi"):
        load_soils(toml_with(tmp_path, "k_phi_kN = 1500.0", "k_phi_kN = -1500.0"))


def test_zero_k_c_is_allowed(tmp_path):
    library = load_soils(toml_with(tmp_path, "k_c_kN = 20.0", "k_c_kN = 0"))
    assert library["garden_loam"].k_c == 0.0


def test_nan_value_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"soil #1 \('garden_loam'\): k_phi_kN must be finite"):
        load_soils(toml_with(tmp_path, "k_phi_kN = 1500.0", "k_phi_kN = nan"))


def test_infinite_value_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="n must be finite"):
        load_soils(toml_with(tmp_path, "n = 0.9", "n = inf"))


def test_string_value_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="k_c_kN must be a number, got '20'"):
        load_soils(toml_with(tmp_path, "k_c_kN = 20.0", 'k_c_kN = "20"'))


def test_non_number_in_csv_is_rejected(tmp_path):
    text = "key,name,n,k_c_kN,k_phi_kN,cohesion_kPa,friction_angle_deg\nx,X,0.9,lots,1,1,1\n"
    with pytest.raises(SoilError, match="k_c_kN must be a number, got 'lots'"):
        load_soils(write(tmp_path, text, "bad.csv"))


def test_missing_field_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"missing field\(s\) \['cohesion_kPa'\]"):
        load_soils(toml_with(tmp_path, "cohesion_kPa = 4.0\n", ""))


def test_unknown_field_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"unknown field 'k_phi' \(did you mean 'k_phi_kN'\?\)"):
        load_soils(toml_with(tmp_path, "k_phi_kN = 1500.0", "k_phi_kN = 1500.0\nk_phi = 1.5e6"))


def test_duplicate_key_in_one_file_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="duplicate soil key 'garden_loam'"):
        load_soils(write(tmp_path, GOOD_TOML + GOOD_TOML.replace("Garden loam", "Other")))


def test_key_of_a_shipped_soil_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="duplicate soil key 'snow_us'"):
        load_soils(toml_with(tmp_path, 'key = "garden_loam"', 'key = "snow_us"'))


def test_name_of_a_shipped_soil_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="reuses 'lete sand'"):
        load_soils(toml_with(tmp_path, 'name = "Garden loam"', 'name = "LETE Sand"'))


def test_key_with_a_comma_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="key must be lowercase"):
        load_soils(toml_with(tmp_path, 'key = "garden_loam"', 'key = "garden,loam"'))


def test_malformed_toml_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="malformed TOML") as info:
        load_soils(write(tmp_path, "[[soil]\nkey = 'x'\n"))
    assert isinstance(info.value.__cause__, tomllib.TOMLDecodeError)


def test_missing_file_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="cannot read soil file"):
        load_soils(tmp_path / "absent.toml")


def test_unsupported_file_type_is_rejected(tmp_path):
    with pytest.raises(SoilError, match=r"use \.toml or \.csv"):
        load_soils(write(tmp_path, GOOD_TOML, "soils.json"))


def test_file_without_soils_is_rejected(tmp_path):
    with pytest.raises(SoilError, match="defines no soils"):
        load_soils(write(tmp_path, "# nothing here\n"))


def test_soil_built_in_code_is_validated():
    with pytest.raises(SoilError, match=r"soil 'Bad'.*n = 3.2"):
        Soil("Bad", n=3.2, k_c=0.0, k_phi=1.0, cohesion_pa=0.0, friction_angle_rad=0.0, source="")


def test_negative_load_is_rejected():
    with pytest.raises(GaitbounceError, match=r"load_n must be >= 0 N"):
        bekker_sinkage([1.0, -0.1], B_M, D_M, get_soil("snow_us"))


def test_nan_load_is_rejected():
    with pytest.raises(GaitbounceError, match="load_n must be finite"):
        bekker_sinkage(np.array([np.nan]), B_M, D_M, get_soil("snow_us"))


@pytest.mark.parametrize(("width", "diameter"), [(0.0, D_M), (B_M, -0.025), (B_M, np.inf)])
def test_non_positive_fingertip_size_is_rejected(width, diameter):
    with pytest.raises(GaitbounceError, match="must be a finite number > 0 m"):
        bekker_sinkage(W_N, width, diameter, get_soil("snow_us"))


def test_something_other_than_a_soil_is_rejected():
    with pytest.raises(SoilError, match="sequence of Soil"):
        sinkage_table(W_N, B_M, D_M, ["snow_us"])


# --- --soil-file on the commands that take --soils ------------------------------------------
TWO_SOILS = GOOD_TOML + GOOD_TOML.replace("garden_loam", "stiff_clay").replace(
    "Garden loam", "Stiff clay"
).replace("k_phi_kN = 1500.0", "k_phi_kN = 4000.0")


@pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated")  # meshcat
def test_soil_file_option_adds_soils_to_evaluate_classify_evolve_and_reproduce(tmp_path, capsys):
    import json

    from gaitbounce.cli import main
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.robot import Robot

    path = write(tmp_path, TWO_SOILS)
    chosen = ["--soils", "garden_loam,stiff_clay,dry_sand_lll", "--soil-file", str(path)]
    library = load_soils(path)
    soils = [library["garden_loam"], library["stiff_clay"], library["dry_sand_lll"]]
    assert soils[1].k_phi == 4000.0e3
    expected = Evaluator(Robot.default(), soils).evaluate(Gait.preset("swimming").genome).row(0)
    assert main(["evaluate", "swimming", *chosen]) == 0
    out = capsys.readouterr().out
    assert "soils: Garden loam, Stiff clay, Dry sand (LLL)" in out
    assert f"{expected['discriminability']:.4e} rad^2" in out
    assert main(["classify", "swimming", *chosen, "--trials", "3"]) == 0
    assert "  Stiff clay" in capsys.readouterr().out
    run = tmp_path / "run"
    small = ["--population", "12", "--generations", "1", "--no-progress", "--no-figures"]
    assert main(["evolve", "--out", str(run), *chosen, *small]) == 0
    doc = json.loads((run / "config.json").read_text())
    assert doc["settings"]["soil_file"] == str(path)
    assert [s["name"] for s in doc["soils"]] == ["Garden loam", "Stiff clay", "Dry sand (LLL)"]
    assert doc["soils"][1]["k_phi"] == 4000.0e3
    assert main(["evolve", "--resume", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    path.write_text(TWO_SOILS.replace("k_phi_kN = 4000.0", "k_phi_kN = 4100.0"))
    assert main(["evolve", "--resume", str(run), "--no-progress"]) == 1
    assert "the soils' parameters differ" in capsys.readouterr().err
    path.write_text(TWO_SOILS)
    fig6 = tmp_path / "fig6"
    argv = ["reproduce", "--out", str(fig6), "--seeds", "0", *chosen, *small, "--no-simulate"]
    assert main(argv) == 0
    summary = json.loads((fig6 / "summary.json").read_text())
    assert summary["soils"] == ["Garden loam", "Stiff clay", "Dry sand (LLL)"]
    assert summary["settings"]["soil_file"] == str(path)
    capsys.readouterr()
    assert main(["evaluate", "swimming", "--soil-file", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "error: --soil-file adds soils to the library; name the ones to compare with --soils"
    ]
    assert (
        main(
            [
                "view",
                "swimming",
                "--soil",
                "stiff_clay",
                "--soil-file",
                str(path),
                "--html",
                str(tmp_path / "v.html"),
            ]
        )
        == 0
    )
    assert "swimming on Stiff clay: " in capsys.readouterr().out
