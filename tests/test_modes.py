"""Modes as enumerations: the observation mode, the seeker site, the noise kinds and the formation
frame are converted to their members once, at construction, refuse other values naming the field
and the choices, and read as their values wherever text is printed or serialised."""

import json
import pickle

import pytest

from uav_pursuit_env.checks import Choice
from uav_pursuit_env.scenarios import NoiseConfig, make_scenario
from uav_pursuit_env.sim.formation import FormationFrame
from uav_pursuit_env.sim.observations import ObservationLayout, ObsMode
from uav_pursuit_env.sim.sensors import NoiseKind, Seeker, SeekerMode


def test_a_scenario_holds_members_converted_from_strings():
    sc = make_scenario("cooperative", obs_mode="estimate", seeker="ground", formation_frame="heading",
                       noise=NoiseConfig(seeker="colored", gps="colored"))
    assert sc.obs_mode is ObsMode.ESTIMATE and sc.seeker is SeekerMode.GROUND
    assert sc.formation_frame is FormationFrame.HEADING
    assert sc.noise.seeker is NoiseKind.COLORED and sc.noise.gps is NoiseKind.COLORED
    assert sc.replace(obs_mode="truth").obs_mode is ObsMode.TRUTH
    assert sc.make_seeker().mode is SeekerMode.GROUND
    assert ObservationLayout(3, "measurement").obs_mode is ObsMode.MEASUREMENT
    defaults = make_scenario("cooperative")
    for value in (defaults.obs_mode, defaults.seeker, defaults.formation_frame, defaults.noise.seeker):
        assert isinstance(value, Choice)


@pytest.mark.parametrize("make, message", [
    (lambda: make_scenario("cooperative", obs_mode="psychic"),
     "obs_mode must be one of ('truth', 'measurement', 'estimate'), got 'psychic'"),
    (lambda: make_scenario("cooperative", seeker="eye"), "seeker must be one of ('onboard', 'ground'), got 'eye'"),
    (lambda: make_scenario("cooperative", formation_frame=3), "formation_frame must be one of ('world', 'heading'), got 3"),
    (lambda: NoiseConfig(seeker="pink"), "noise.seeker must be one of ('white', 'colored', 'range'), got 'pink'"),
    (lambda: NoiseConfig(gps=NoiseKind.RANGE), "noise.gps must be one of ('white', 'colored'), got 'range'"),
    (lambda: Seeker(mode=None), "mode must be one of ('onboard', 'ground'), got None"),
    (lambda: ObservationLayout(3, ["truth"]), "obs_mode must be one of"),
])
def test_other_values_are_refused_naming_the_field_and_the_choices(make, message):
    with pytest.raises(ValueError) as err:
        make()
    assert message in str(err.value)


def test_members_read_as_their_values():
    sc = make_scenario("cooperative", obs_mode="measurement", seeker="ground")
    assert sc.obs_mode == "measurement" and str(sc.obs_mode) == "measurement"
    assert f"obs_mode {sc.obs_mode}, {sc.seeker:>7s}" == "obs_mode measurement,  ground"
    assert json.dumps({"obs_mode": sc.obs_mode, sc.noise.gps: sc.formation_frame}) == \
        '{"obs_mode": "measurement", "white": "world"}'
    assert repr(sc.make_seeker()).startswith("Seeker(mode='ground', ")
    again = pickle.loads(pickle.dumps(sc))
    assert again == sc and again.obs_mode is ObsMode.MEASUREMENT


def test_what_each_observation_mode_runs():
    assert [m for m in ObsMode if m.takes_readings] == [ObsMode.MEASUREMENT, ObsMode.ESTIMATE]
    assert [m for m in ObsMode if m.runs_filters] == [ObsMode.ESTIMATE]
    assert [m for m in ObsMode if m.observes_readings] == [ObsMode.MEASUREMENT]
