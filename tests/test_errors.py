"""A misspelt name is reported the same way everywhere (`gaitbounce.errors.unknown_text`,
`choice_text`): the name as given, plainly quoted, the closest valid one, and the valid ones."""

from __future__ import annotations

import json

import pytest

from gaitbounce.errors import ConfigError, GaitbounceError, choice_text, did_you_mean, unknown_text
from gaitbounce.evolution.config import RunConfig
from gaitbounce.evolution.ga import GASettings
from gaitbounce.model.evaluator import EvaluatorSettings
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import get_soil
from gaitbounce.physics.simulate import SimulationSettings
from gaitbounce.sensing.noise import NoiseSettings


def test_did_you_mean_picks_the_closest_name_or_none():
    assert did_you_mean("mutaton_step_deg", ["elite", "mutation_step_deg"]) == (
        " (did you mean 'mutation_step_deg'?)"
    )
    assert did_you_mean("SNOW_US", ["snow_us", "lete_sand"]) == " (did you mean 'snow_us'?)"
    assert did_you_mean("mud", ["snow_us", "lete_sand"]) == ""
    assert did_you_mean(3, ["3"]) == ""  # only a misspelt string gets a suggestion
    assert unknown_text("key", ["objectiv", "zzz"], ["objective", "seed"]) == (
        "unknown keys 'objectiv' (did you mean 'objective'?), 'zzz'; valid: objective, seed"
    )
    assert choice_text("cull", "exat", ("exact", "paper", "none")) == (
        "cull must be one of exact, paper, none; got 'exat' (did you mean 'exact'?)"
    )


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: GASettings.from_mapping({"mutaton_step_deg": 3}),
         "unknown ga setting 'mutaton_step_deg' (did you mean 'mutation_step_deg'?); valid: "
         "population, elite, selection,"),
        (lambda: EvaluatorSettings.from_mapping({"sample_rte_hz": 50}),
         "unknown evaluator setting 'sample_rte_hz' (did you mean 'sample_rate_hz'?); valid: "
         "joint_speed_rad_s, sample_rate_hz,"),
        (lambda: NoiseSettings.from_mapping({"sensor_noise": 1.0}),
         "unknown noise setting 'sensor_noise' (did you mean 'sensor_noise_deg'?); valid: "
         "sensor_noise_deg, soil_variability,"),
        (lambda: SimulationSettings.from_mapping({"frictin": 0.5}),
         "unknown simulation setting 'frictin' (did you mean 'friction'?); valid: "
         "joint_speed_rad_s, cycles,"),
        (lambda: RunConfig.from_dict({"generatons": 3}, where="run.toml"),
         "run.toml: unknown key 'generatons' (did you mean 'generations'?); valid: objective, "
         "soils,"),
        (lambda: RunConfig.from_dict({"weights": {"distanse": 2.0}}),
         "weights for objective 'disc+distance': unknown weight 'distanse' (did you mean "
         "'distance'?); valid: discriminability, distance"),
        (lambda: RunConfig.from_dict({"objective": "efficency"}),
         "objective must be one of discriminability, distance, probe, energy, efficiency, "
         "disc+distance, robust, classification, classification-cycle, "
         "classification-independent, classification-pareto, pareto or a plug-in "
         "'module:function'; got 'efficency' (did you mean 'efficiency'?)"),
        (lambda: GASettings(crossover="two_pont"),
         "ga.crossover must be one of one_point, two_point, uniform; got 'two_pont' (did you "
         "mean 'two_point'?)"),
        (lambda: NoiseSettings(soil_model="stifness"),
         "soil_model must be one of stiffness, independent; got 'stifness' (did you mean "
         "'stiffness'?)"),
        (lambda: Gait.preset("swimmin"),
         "unknown gait preset 'swimmin' (did you mean 'swimming'?); valid presets: swimming, "
         "probe"),
        (lambda: get_soil("lete snd"),
         "unknown soil 'lete snd' (did you mean 'lete_sand'?); valid keys: snow_us,"),
        (lambda: get_soil("Dry sand (LL)"),
         "unknown soil 'Dry sand (LL)' (did you mean 'Dry sand (LLL)'?); valid keys: snow_us,"),
    ],
)  # fmt: skip
def test_a_misspelt_key_or_choice_is_named_plainly_with_the_closest_valid_one(build, message):
    with pytest.raises(GaitbounceError) as info:
        build()
    text = str(info.value)
    assert text.startswith(message), text
    assert "['" not in text and "\"'" not in text  # no list of quoted reprs


def test_a_gait_file_with_a_misspelt_key_names_it(tmp_path):
    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"genome": Gait.preset("probe").genome.tolist(), "nmae": "x"}))
    with pytest.raises(GaitbounceError) as info:
        Gait.from_json(path)
    assert str(info.value) == (
        f"{path}: unknown key 'nmae' (did you mean 'name'?); allowed: name, genome, robot, metadata"
    )


def test_several_unknown_keys_are_all_named_in_the_order_given():
    with pytest.raises(ConfigError) as info:
        GASettings.from_mapping({"zeta": 1, "elitte": 2})
    assert str(info.value).startswith(
        "unknown ga settings 'zeta', 'elitte' (did you mean 'elite'?); valid: population,"
    )
