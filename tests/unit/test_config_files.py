"""Bad configuration, scenario and state input: clear errors naming the file and the field."""
import math

import pytest

from quav_autopilot.control.cascade import FlightController, NonFiniteInput
from quav_autopilot.control.config import controller_config, load_controller_config
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.guidance import paper_mission
from quav_config import ConfigError
from quav_sitl_plant.scenario import builtin_scenarios, load_scenario


def test_builtin_scenarios_load():
    assert {"S1", "S2", "S3", "S4", "S5", "ground"} <= set(builtin_scenarios())
    s5 = load_scenario("S5")
    assert s5.wrench.force_world == (0.0, 0.0, 2.0) and s5.wrench.torque_euler == (0.05, 0.05, 0.05)
    assert s5.autopilot == {"estimator.feedback": True}
    assert load_scenario("S2").mass == 0.975 and load_scenario("S1").mass is None


@pytest.mark.parametrize("text, field", [
    ('description = "no name"\n', "name"),
    ('name = "x"\nstart = "moon"\n', "start"),
    ('name = "x"\n[plant]\nmass = -1.0\n', "plant.mass"),
    ('name = "x"\n[plant]\nmas = 1.0\n', "plant.mas"),
    ('name = "x"\n[plant.wrench]\nforce_world = [0.0, 0.0, nan]\n', "plant.wrench.force_world[2]"),
    ('name = "x"\n[plant.wrench]\nforce_world = [0.0, 2.0]\n', "plant.wrench.force_world"),
])
def test_bad_scenario_file_names_field_and_file(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(str(path))
    assert err.value.field == field
    assert str(path) in str(err.value) and field in str(err.value)


def test_unknown_scenario_and_broken_toml(tmp_path):
    with pytest.raises(ConfigError, match="no such scenario"):
        load_scenario("S9")
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(str(path))


@pytest.mark.parametrize("override, field", [
    ({"outer.k1": [1.0, 2.0]}, "outer.k1"),
    ({"inner.lambda1": [1.0, -1.0, 1.0]}, "inner.lambda1[1]"),
    ({"inner.epsilon": [1.0, 0.0, 1.0]}, "inner.epsilon[1]"),
    ({"model.inertia": "nominal"}, "model.inertia"),
    ({"estimator.coefficients": [100.0, float("nan")]}, "estimator.coefficients[1]"),
    ({"estimator.feedback": "yes"}, "estimator.feedback"),
    ({"rates.control_hz": 1e9}, "rates.control_hz"),
    ({"mixer.gain": 1.0}, "mixer.gain"),
    ({"mixer.omega_min": 2000.0}, "mixer.omega_min"),
])
def test_bad_controller_setting_names_the_field(override, field):
    with pytest.raises(ConfigError) as err:
        controller_config(overrides=override)
    assert err.value.field == field


def test_controller_file_missing_field(tmp_path):
    path = tmp_path / "ctrl.toml"
    path.write_text('[model]\ng = 9.81\nc_t = 3.13e-5\nc_q = 7.5e-7\narm = 0.23\n'
                    '[model.inertia_sets]\ntable = [1e-3, 1e-3, 1e-3]\n"as-simulated" = [1e-3, 1e-3, 1e-3]\n')
    with pytest.raises(ConfigError) as err:
        load_controller_config(str(path))
    assert err.value.field == "model.mass" and str(path) in str(err.value)


def test_nan_state_or_reference_never_enters_the_controller():
    ctrl = FlightController(controller_config())
    ref = paper_mission().sample(0.0)
    good = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    u0 = ctrl.step(good, ref)
    integrals = (ctrl.outer.iz, ctrl.inner.i_phi)
    for bad in (VehicleState(0.001, (math.nan, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                VehicleState(0.001, (0.0, 0.0, -2.0), (0.0, math.inf, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))):
        with pytest.raises(NonFiniteInput):
            ctrl.step(bad, ref)
    assert (ctrl.outer.iz, ctrl.inner.i_phi) == integrals and ctrl.commands == u0
    bad_ref = type(ref)(ref.p, ref.v, (0.0, math.nan, 0.0), ref.j, ref.yaw, ref.yaw_rate, ref.yaw_acc)
    with pytest.raises(NonFiniteInput):
        ctrl.step(good, bad_ref)


def test_gain_profiles():
    from quav_autopilot.control.config import load_profile, profile_names
    assert {"paper", "robust"} <= set(profile_names())
    assert load_profile("paper") == {}
    robust = controller_config(overrides=load_profile("robust"))
    assert robust.inner.k1 == (40.0, 40.0, 40.0) and robust.estimator_coefficients == (20.0,)
    with pytest.raises(ConfigError, match="no such profile"):
        load_profile("fast")


def test_bad_profile_names_the_file(tmp_path):
    from quav_autopilot.control.config import load_profile
    path = tmp_path / "p.toml"
    path.write_text('[overrides]\n"inner.k1" = [1.0, 2.0]\n')
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert err.value.field == "inner.k1" and str(path) in str(err.value)


def test_robust_profile_tolerates_ten_milliseconds_of_delay():
    """The reason for the robust profile: the paper's gains diverge with a few periods of latency."""
    from gcs_tools.offline import build_run, fly
    from quav_autopilot.control.config import load_profile
    s = fly(build_run("S5", controller_overrides=load_profile("robust"), actuation_delay=10), duration=20.0)
    assert max(s["peak"]["pos"]) < 2e-2
    paper = fly(build_run("S5", actuation_delay=3), duration=5.0)
    assert max(paper["peak"]["pos"]) > 1.0          # diverged
