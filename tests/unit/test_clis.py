"""Every command line builds and parses its documented options (an argparse conflict fails here, not in a flight)."""
from gcs_tools import sitl_cli
from quav_autopilot import cli as autopilot_cli
from quav_sitl_plant import cli as plant_cli


def test_autopilot_options():
    a = autopilot_cli.build_parser().parse_args(
        ["--instance", "2", "--transport", "zenoh", "--profile", "robust", "--set", "estimator.feedback=true",
         "--no-lockstep", "--gcs-port", "0", "--gcs-remote", "127.0.0.1:14550", "--cprofile", "x.prof"])
    assert a.instance == 2 and a.profile == "robust" and a.no_lockstep and a.cprofile == "x.prof"


def test_sitl_options():
    p = sitl_cli.build_parser()
    a = p.parse_args(["run", "--scenario", "S5", "--transport", "zenoh", "--no-lockstep", "--profile", "paper"])
    assert a.scenario == "S5" and a.no_lockstep and a.profile == "paper"
    a = p.parse_args(["offline", "--scenario", "S3", "--json", "--profile", "robust", "--delay", "1"])
    assert a.json and a.delay == 1


def test_plant_options():
    a = plant_cli.build_parser().parse_args(["--scenario", "S4", "--speed", "0", "--transport", "zenoh", "--no-lockstep"])
    assert a.scenario == "S4" and a.speed == 0.0
