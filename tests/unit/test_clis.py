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


def test_out_may_be_a_directory_for_the_autopilot_and_the_plant(tmp_path):
    """`--out DIR` (as quav-sitl run --out takes) writes DIR/autopilot.mcap, or DIR/plant.mcap; it used to
    end the autopilot in an IsADirectoryError traceback. An unwritable log is one clear line, exit 2."""
    import subprocess
    import sys

    from quav_wire.transport import free_port

    a = plant_cli.build_parser().parse_args(["--out", str(tmp_path)])
    assert plant_cli.config_from_args(a, []).out == str(tmp_path / "plant.mcap")
    a = plant_cli.build_parser().parse_args(["--out", str(tmp_path / "p.mcap")])
    assert plant_cli.config_from_args(a, []).out == str(tmp_path / "p.mcap")
    base = [sys.executable, "-m", "quav_autopilot.cli", "--plant-port", str(free_port("udp")), "--gcs-port", "0",
            "--gcs-remote", f"127.0.0.1:{free_port('udp')}", "--silence-timeout", "0.3"]
    # no plant: the autopilot gives up after 0.3 s of silence (exit 3); the subprocess timeout bounds a hang
    r = subprocess.run(base + ["--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stderr
    assert (tmp_path / "autopilot.mcap").stat().st_size > 0
    (tmp_path / "file").write_text("")
    r = subprocess.run(base + ["--out", str(tmp_path / "file" / "x.mcap")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "cannot write the log" in r.stderr and "Traceback" not in r.stderr, r.stderr
