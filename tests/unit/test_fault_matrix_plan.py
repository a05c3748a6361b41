"""Which flights benchmarks/fault_matrix.py flies in each mode (the plan only; no flight)."""
import importlib.util
from pathlib import Path

from quav_sitl_plant.faults.catalogue import KINDS

_spec = importlib.util.spec_from_file_location(
    "fault_matrix", Path(__file__).resolve().parents[2] / "benchmarks" / "fault_matrix.py")
fm = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fm)


def test_every_catalogue_kind_has_magnitudes():
    assert set(fm.MAGNITUDES) == set(KINDS)


def test_quick_flies_one_magnitude_per_kind_and_a_few_kinds_on_the_ground():
    p = fm.plan(["paper", "ground"], quick=True)
    paper = [f for f in p if f[0] == "paper"]
    ground = [f for f in p if f[0] == "ground"]
    assert [f[1] for f in paper] == list(fm.MAGNITUDES)                 # each kind once, its first magnitude
    assert all(f[2:] == fm.MAGNITUDES[f[1]][0] for f in paper)
    assert [f[1] for f in ground] == [k for k in fm.MAGNITUDES if k in fm.QUICK_GROUND]


def test_every_magnitude_and_full_fly_all_of_them_on_both_missions():
    n = sum(len(m) for m in fm.MAGNITUDES.values())
    every = fm.plan(["paper", "ground"], quick=True, every=True)
    assert len(every) == 2 * n and every == fm.plan(["paper", "ground"], quick=False)
    assert len({(f[0], f[1], f[2], repr(f[3])) for f in every}) == 2 * n      # no flight twice
    only = fm.plan(["paper"], quick=True, kinds=["wind"])
    assert only == [("paper", "wind", *fm.MAGNITUDES["wind"][0])]
