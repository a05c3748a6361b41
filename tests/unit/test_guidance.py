"""Guidance: time law, path primitives, the paper mission, and the mission file loader."""
from __future__ import annotations

import math
import random

import pytest

from quav_config import ConfigError
from quav_autopilot.guidance import (
    AXES, Helix, HelixItem, HoldItem, Line, LineItem, Mission, S_DOT_PEAK, chain, helix_frame,
    load_mission, mission_from_dict, paper_mission, septic, time_law,
)

PI = math.pi


def close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def rel_close(a, b, rtol, scale):
    """Component-wise |a - b| <= rtol * max(scale, 1)."""
    return close(a, b, rtol * max(scale, 1.0))


def norm(v):
    return math.sqrt(sum(c * c for c in v))


# ---- time law ---------------------------------------------------------------------------------

def test_septic_boundary_and_midpoint_values():
    assert septic(0.0) == (0.0, 0.0, 0.0, 0.0)
    assert septic(1.0) == (1.0, 0.0, 0.0, 0.0)
    s, ds, dds, ddds = septic(0.5)
    assert s == pytest.approx(0.5, abs=1e-15)
    assert ds == pytest.approx(2.1875, abs=1e-12) and S_DOT_PEAK == 2.1875
    assert dds == pytest.approx(0.0, abs=1e-12)
    assert ddds == pytest.approx(-52.5, abs=1e-10)  # 840 tau (1 - tau)(5 tau^2 - 5 tau + 1)


def test_septic_clamped_outside_and_smooth_at_the_ends():
    assert septic(-0.3) == (0.0, 0.0, 0.0, 0.0)
    assert septic(1.7) == (1.0, 0.0, 0.0, 0.0)
    # approaching the ends, every derivative goes to zero (no jump when clamping takes over)
    for tau in (1e-6, 1 - 1e-6):
        s, ds, dds, ddds = septic(tau)
        assert abs(ds) < 1e-15 and abs(dds) < 1e-9 and abs(ddds) < 1e-3
        assert s == pytest.approx(round(tau), abs=1e-20 if tau < 0.5 else 1e-15)


@pytest.mark.parametrize("T", [1.0, 20.0, 40.0])
def test_time_law_derivatives_match_finite_differences(T):
    t0 = 3.0
    h = 1e-5 * T
    for tau in (0.05, 0.2, 0.37, 0.5, 0.71, 0.93):
        t = t0 + tau * T
        m, _, p = (time_law(t + k * h, t0, T) for k in (-1, 0, 1))
        s, sd, sdd, sddd = time_law(t, t0, T)
        for i, deriv in ((0, sd), (1, sdd), (2, sddd)):
            fd = (p[i] - m[i]) / (2 * h)
            assert fd == pytest.approx(deriv, rel=1e-6, abs=1e-9 / T ** (i + 1))


@pytest.mark.parametrize("T", [20.0, 40.0])
def test_time_law_speed_peak_is_at_half_time(T):
    samples = [time_law(k * T / 2000, 0.0, T) for k in range(2001)]
    sds = [x[1] for x in samples]
    k_max = max(range(len(sds)), key=sds.__getitem__)
    assert k_max == 1000
    assert max(sds) == pytest.approx(2.1875 / T, rel=1e-12)
    assert min(sds) >= 0.0
    ss = [x[0] for x in samples]
    assert all(b >= a for a, b in zip(ss, ss[1:]))


# ---- primitives -------------------------------------------------------------------------------

def _primitives():
    return [
        Line((0.3, -1.0, 2.0), (2.5, 1.0, -3.0)),
        Helix((0.0, 0.0, -2.0), "x", 1.5, 0.5, 6 * PI),
        Helix((1.0, 2.0, 3.0), "y", 0.7, 0.4, -2.5),
        Helix((2.5, 1.0, -3.0), "z", -1.5, 0.75, 3 * PI),
        Helix((0.1, 0.2, 0.3), (1.0, 1.0, 1.0), 2.0, 1.2, 5.0, centre_dir=(1.0, -1.0, 0.0)),
    ]


@pytest.mark.parametrize("prim", _primitives(), ids=lambda p: type(p).__name__)
def test_primitive_derivatives_wrt_s_match_finite_differences(prim):
    h = 1e-6
    for s in (0.0, 0.13, 0.5, 0.77, 1.0):
        d = prim.at(s)
        dm, dp = prim.at(s - h), prim.at(s + h)
        for k in range(3):
            fd = tuple((dp[k][c] - dm[k][c]) / (2 * h) for c in range(3))
            assert rel_close(fd, d[k + 1], 1e-6, norm(d[k + 1])), (s, k, fd, d[k + 1])


@pytest.mark.parametrize("prim", _primitives(), ids=lambda p: type(p).__name__)
def test_chained_derivatives_wrt_t_match_finite_differences(prim):
    T, t0 = 25.0, 2.0

    def pvaj(t):
        s, sd, sdd, sddd = time_law(t, t0, T)
        return chain(prim.at(s), sd, sdd, sddd)

    h = 1e-4
    for tau in (0.1, 0.22, 0.5, 0.64, 0.9):  # s'' != 0 at most of these: the 3 p'' sd sdd term counts
        t = t0 + tau * T
        x, xm, xp = pvaj(t), pvaj(t - h), pvaj(t + h)
        for k in range(3):
            fd = tuple((xp[k][c] - xm[k][c]) / (2 * h) for c in range(3))
            assert rel_close(fd, x[k + 1], 1e-6, norm(x[k + 1])), (tau, k, fd, x[k + 1])


def test_line_endpoints():
    line = Line((1.0, 2.0, 3.0), (4.0, -2.0, 0.0))
    assert line.at(0.0)[0] == (1.0, 2.0, 3.0)
    assert line.at(1.0)[0] == (4.0, -2.0, 0.0) == line.end
    assert line.at(0.25)[0] == pytest.approx((1.75, 1.0, 2.25))


def test_axis_shorthands_are_right_handed_orthonormal_cyclic_frames():
    expected_w = {"x": (0, 0, 1), "y": (1, 0, 0), "z": (0, 1, 0)}
    for name in ("x", "y", "z"):
        a, u, w = helix_frame(name)
        assert (a, u) == AXES[name]
        assert close(w, expected_w[name], 0.0)
    a, u, w = helix_frame((0.0, 0.0, 2.0), (3.0, 0.0, 0.0))
    assert close(a, (0, 0, 1), 1e-15) and close(u, (1, 0, 0), 1e-15) and close(w, (0, 1, 0), 1e-15)


def test_paper_helices_follow_the_notes_formulas():
    x0, y0, z0 = 0.0, 0.0, -2.0
    h1 = Helix((x0, y0, z0), "x", 1.5, 0.5, 6 * PI)
    x3, y3, z3 = 2.5, 1.0, -3.0
    h3 = Helix((x3, y3, z3), "z", -1.5, 0.75, 3 * PI)
    for s in (0.0, 0.04, 0.25, 0.5, 0.61, 1.0):
        assert close(h1.at(s)[0], (x0 + 1.5 * s, y0 + 0.5 - 0.5 * math.cos(6 * PI * s),
                                   z0 - 0.5 * math.sin(6 * PI * s)), 1e-12)
        assert close(h3.at(s)[0], (x3 + 0.75 - 0.75 * math.cos(3 * PI * s),
                                   y3 - 0.75 * math.sin(3 * PI * s), z3 - 1.5 * s), 1e-12)
    assert close(h1.end, (1.5, 0.0, -2.0), 1e-12)
    assert close(h3.end, (4.0, 1.0, -4.5), 1e-12)
    # a general axis that equals a shorthand gives the same path
    hv = Helix((x3, y3, z3), (0.0, 0.0, 1.0), -1.5, 0.75, 3 * PI, centre_dir=(1.0, 0.0, 0.0))
    assert close(hv.at(0.3)[0], h3.at(0.3)[0], 1e-15)


def test_helix_stays_on_its_cylinder():
    h = Helix((0.1, 0.2, 0.3), (1.0, 1.0, 1.0), 2.0, 1.2, 5.0, centre_dir=(1.0, -1.0, 0.0))
    a, u, _ = h.a, h.u, h.w
    centre = tuple(h.p0[i] + 1.2 * u[i] for i in range(3))
    for s in (0.0, 0.3, 0.8, 1.0):
        p = h.at(s)[0]
        r = tuple(p[i] - centre[i] for i in range(3))
        along = sum(r[i] * a[i] for i in range(3))
        radial = tuple(r[i] - along * a[i] for i in range(3))
        assert along == pytest.approx(2.0 * s, abs=1e-12)
        assert norm(radial) == pytest.approx(1.2, abs=1e-12)


@pytest.mark.parametrize("kwargs, word", [
    (dict(axis="w"), "axis"),
    (dict(axis=(0.0, 0.0, 1.0)), "centre_dir"),
    (dict(axis=(0.0, 0.0, 0.0), centre_dir=(1.0, 0.0, 0.0)), "axis"),
    (dict(axis="z", centre_dir=(1.0, 0.0, 1.0)), "orthogonal"),
    (dict(axis="z", radius=-0.1), "radius"),
])
def test_helix_rejects_bad_geometry(kwargs, word):
    args = dict(p0=(0.0, 0.0, 0.0), axis="z", advance=1.0, radius=0.5, angle=1.0) | kwargs
    with pytest.raises(ValueError, match=word):
        Helix(**args)


# ---- the paper mission ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper():
    return paper_mission()


@pytest.fixture(scope="module")
def paper_dense(paper):
    m = paper_mission()  # own instance: sampling state must not leak into other tests
    return [m.sample(k * 1e-3) for k in range(150_001)]


def test_paper_timeline(paper):
    assert paper.name == "paper"
    assert paper.duration == 150.0
    assert paper.item_starts == (0.0, 55.0, 85.0)
    assert paper.motion_ends == (40.0, 75.0, 125.0)
    assert paper.item_ends == (55.0, 85.0, 150.0)
    assert [type(i) for i in paper.items] == [HelixItem, LineItem, HelixItem]


@pytest.mark.parametrize("t, p, yaw", [
    (0.0, (0.0, 0.0, -2.0), 0.0),
    (40.0, (1.5, 0.0, -2.0), PI / 4),
    (55.0, (1.5, 0.0, -2.0), PI / 4),
    (75.0, (2.5, 1.0, -3.0), -0.3491),
    (85.0, (2.5, 1.0, -3.0), -0.3491),
    (125.0, (4.0, 1.0, -4.5), 3 * PI / 2),
    (150.0, (4.0, 1.0, -4.5), 3 * PI / 2),
    (20.0, (0.75, 1.0, -2.0), PI / 8),  # helix 1 half way: opposite side of the circle
    (65.0, (2.0, 0.5, -2.5), (PI / 4 - 0.3491) / 2),
])
def test_paper_key_points(paper, t, p, yaw):
    ref = paper.sample(t)
    assert close(ref.p, p, 1e-12), ref.p
    assert ref.yaw == pytest.approx(yaw, abs=1e-12)
    if t in (0.0, 40.0, 55.0, 75.0, 85.0, 125.0, 150.0):
        assert close(ref.v + ref.a + ref.j, (0.0,) * 9, 0.0)  # at rest at every join
        assert ref.yaw_rate == 0.0 and ref.yaw_acc == 0.0


def test_paper_yaw_is_unwrapped_and_first_helix_climbs_first(paper, paper_dense):
    assert paper.sample(150.0).yaw == pytest.approx(4.71238898038469, abs=1e-12)
    first = paper_dense[:40_001]
    assert min(r.p[2] for r in first) == pytest.approx(-2.5, abs=1e-6)
    assert paper_dense[2000].p[2] < -2.0  # z first decreases (a climb in NED)
    # helix 3 stays on its circle about (3.25, 1) in x-y
    for r in paper_dense[85_000:125_001:997]:
        assert math.hypot(r.p[0] - 3.25, r.p[1] - 1.0) == pytest.approx(0.75, abs=1e-12)


def test_paper_segments_and_item_at(paper):
    cases = [(-1.0, -1), (-1e-9, -1), (0.0, 0), (39.9, 0), (40.0, 0), (54.999, 0), (55.0, 1),
             (80.0, 1), (85.0, 2), (149.999, 2), (150.0, 3), (1e6, 3)]
    for t, idx in cases:
        assert paper.item_at(t) == idx, t
        assert paper.sample(t).segment == idx, t
    assert paper.sample(-5.0).p == (0.0, 0.0, -2.0) and paper.sample(-5.0).v == (0.0, 0.0, 0.0)
    assert close(paper.sample(1e6).p, (4.0, 1.0, -4.5), 1e-12)


def test_paper_continuity_at_every_join(paper):
    joins = sorted(set(paper.item_starts + paper.motion_ends + paper.item_ends))
    assert joins == [0.0, 40.0, 55.0, 75.0, 85.0, 125.0, 150.0]
    eps = 1e-9
    for t in joins:
        lo, hi = paper.sample(t - eps), paper.sample(t + eps)
        assert close(lo.p, hi.p, 1e-9), t
        assert close(lo.v, hi.v, 1e-9), t
        assert close(lo.a, hi.a, 1e-9), t
        assert close(lo.j, hi.j, 1e-7), t
        assert lo.yaw == pytest.approx(hi.yaw, abs=1e-9), t
        assert lo.yaw_rate == pytest.approx(hi.yaw_rate, abs=1e-9), t
        assert lo.yaw_acc == pytest.approx(hi.yaw_acc, abs=1e-9), t


def test_paper_peak_demands(paper_dense):
    """Peaks of the largest component, as the notes quote them (|v| 0.515, |a| 0.53, |psi_dot| 0.277).

    The notes' jerk peak, 0.545, was read from the paper's figure; the exact chain rule gives
    rho a^3 sd^3 + rho a |sddd| at tau = 1/2 of helix 1 = 0.5554 (1.9 % more).
    """
    peak = lambda f: max(max(abs(c) for c in f(r)) for r in paper_dense)  # noqa: E731
    v, a, j = peak(lambda r: r.v), peak(lambda r: r.a), peak(lambda r: r.j)
    yr = max(abs(r.yaw_rate) for r in paper_dense)
    assert 0.5 < v <= 0.5155
    assert 0.52 < a <= 0.5315
    assert 0.53 < j <= 0.556
    sd, sddd = 2.1875 / 40, -52.5 / 40 ** 3
    alpha, rho = 6 * PI, 0.5
    assert j == pytest.approx(rho * alpha ** 3 * sd ** 3 - rho * alpha * sddd, rel=1e-9)
    assert j == pytest.approx(0.545, rel=0.02)
    assert 0.27 < yr <= 0.277
    assert yr == pytest.approx((1.5 * PI + 0.3491) * sd, rel=1e-9)


def test_paper_sample_derivatives_match_finite_differences(paper):
    h = 1e-4
    for t in (3.1, 12.0, 20.0, 33.3, 58.0, 66.6, 90.0, 104.2, 121.0):
        r, rm, rp = paper.sample(t), paper.sample(t - h), paper.sample(t + h)
        for lo, hi, d in ((rm.p, rp.p, r.v), (rm.v, rp.v, r.a), (rm.a, rp.a, r.j)):
            fd = tuple((hi[c] - lo[c]) / (2 * h) for c in range(3))
            assert close(fd, d, 1e-6), (t, fd, d)
        assert (rp.yaw - rm.yaw) / (2 * h) == pytest.approx(r.yaw_rate, abs=1e-8)
        assert (rp.yaw_rate - rm.yaw_rate) / (2 * h) == pytest.approx(r.yaw_acc, abs=1e-8)
        assert abs(r.yaw_acc) > 1e-6 or abs(t - 20.0) < 1e-9  # the check is not vacuous


def test_sample_order_does_not_change_the_answer(paper_dense):
    m = paper_mission()
    rng = random.Random(7)
    ks = [rng.randrange(-2000, 152_000) for _ in range(3000)] + list(range(150_000, 0, -4999))
    for k in ks:
        ref = m.sample(k * 1e-3)
        if 0 <= k <= 150_000:
            assert ref == paper_dense[k], k


def test_hold_item_and_relative_line():
    m = Mission((1.0, 2.0, -3.0), [
        HoldItem(2.0),
        LineItem(4.0, delta=(1.0, -1.0, 0.5), hold=1.0, yaw=1.0),
        LineItem(2.0, to=(0.0, 0.0, -1.0)),  # no yaw: keeps 1.0
    ], start_yaw=0.5)
    assert m.duration == 9.0 and m.item_starts == (0.0, 2.0, 7.0)
    r = m.sample(1.0)
    assert r.p == (1.0, 2.0, -3.0) and r.yaw == 0.5 and r.segment == 0 and r.v == (0.0, 0.0, 0.0)
    assert close(m.sample(6.5).p, (2.0, 1.0, -2.5), 1e-15) and m.sample(6.5).yaw == 1.0
    assert m.sample(4.0).yaw == pytest.approx(0.75)
    end = m.sample(9.0)
    assert end.p == (0.0, 0.0, -1.0) and end.yaw == 1.0 and end.segment == 3
    assert m.sample(8.0).yaw_rate == 0.0


@pytest.mark.parametrize("items", [
    [LineItem(0.0, to=(1.0, 0.0, 0.0))],
    [LineItem(1.0, to=(1.0, 0.0, 0.0), hold=-1.0)],
    [LineItem(1.0, to=(1.0, 0.0, 0.0), delta=(1.0, 0.0, 0.0))],
    [LineItem(1.0)],
    [HoldItem(0.0)],
    [HelixItem("x", 1.0, 0.5, 1.0, float("nan"))],
])
def test_mission_rejects_bad_items(items):
    with pytest.raises(ValueError):
        Mission((0.0, 0.0, 0.0), items)


# ---- file form --------------------------------------------------------------------------------

def test_to_dict_round_trips(paper):
    d = paper.to_dict()
    again = mission_from_dict(d, "<dict>")
    assert again.to_dict() == d
    for t in (-1.0, 13.7, 60.0, 100.0, 140.0, 200.0):
        assert again.sample(t) == paper.sample(t)
    m = Mission((1.0, 2.0, 3.0), [
        HoldItem(1.5),
        LineItem(2.0, delta=(0.0, 1.0, 0.0)),
        HelixItem((1.0, 1.0, 0.0), 0.5, 0.3, 4.0, 3.0, hold=2.0, yaw=-1.0, centre_dir=(0.0, 0.0, 1.0)),
    ], start_yaw=0.2, name="mixed")
    d = m.to_dict()
    assert d["item"][0] == {"kind": "hold", "hold": 1.5}
    assert "yaw" not in d["item"][1] and "to" not in d["item"][1]
    again = mission_from_dict(d)
    assert again.to_dict() == d and again.sample(5.1) == m.sample(5.1)


_BASE = """\
name = "t"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "helix"
axis = "x"
advance = 1.5
radius = 0.5
angle = 18.84955592153876
duration = 40.0
hold = 15.0
yaw = 0.7853981633974483
[[item]]
kind = "line"
to = [2.5, 1.0, -3.0]
duration = 20.0
yaw = -0.3491
"""


def _write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def test_base_file_loads(tmp_path):
    m = load_mission(_write(tmp_path, _BASE))
    assert m.duration == 75.0 and close(m.sample(75.0).p, (2.5, 1.0, -3.0), 1e-12)


@pytest.mark.parametrize("old, new, field, words", [
    ("radius = 0.5\n", "", "item[0].radius", "missing"),
    ("radius = 0.5\n", "radius = 0.5\nradius_m = 1.0\n", "item[0].radius_m", "unknown"),
    ("duration = 20.0", "duration = -3.0", "item[1].duration", "below the minimum"),
    ("duration = 40.0", "duration = 0.0", "item[0].duration", "below the minimum"),
    ("yaw = -0.3491", "yaw = nan", "item[1].yaw", "finite"),
    ('axis = "x"', 'axis = "w"', "item[0].axis", "not one of"),
    ('axis = "x"', "axis = [1.0, 0.0]", "item[0].axis", "3 numbers"),
    ('axis = "x"', "axis = [1.0, 0.0, 0.0]", "item[0].centre_dir", "missing"),
    ('axis = "x"', "axis = [1.0, 0.0, 0.0]\ncentre_dir = [1.0, 1.0, 0.0]", "item[0].centre_dir",
     "orthogonal"),
    ("radius = 0.5", "radius = -0.5", "item[0].radius", "below the minimum"),
    ("hold = 15.0", "hold = -1.0", "item[0].hold", "below the minimum"),
    ('kind = "line"', 'kind = "spline"', "item[1].kind", "not one of"),
    ('kind = "line"\n', "", "item[1].kind", "missing"),
    ("to = [2.5, 1.0, -3.0]", "to = [2.5, 1.0, -3.0]\ndelta = [1.0, 1.0, -1.0]", "item[1].to",
     "exactly one"),
    ("to = [2.5, 1.0, -3.0]\n", "", "item[1].to", "exactly one"),
    ("start = [0.0, 0.0, -2.0]\n", "", "start", "missing"),
    ("start_yaw = 0.0", "start_yaw = 0.0\nspeed = 2.0", "speed", "unknown"),
    ("start_yaw = 0.0", 'start_yaw = "north"', "start_yaw", "expected a number"),
])
def test_loader_errors_name_file_and_field(tmp_path, old, new, field, words):
    assert old in _BASE
    path = _write(tmp_path, _BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    err = info.value
    assert err.field == field
    assert err.source == str(path)
    assert "bad.toml" in str(err) and f"'{field}'" in str(err) and words in str(err)


def test_loader_rejects_hold_item_without_time_and_missing_items(tmp_path):
    text = _BASE + '[[item]]\nkind = "hold"\nhold = 0.0\n'
    with pytest.raises(ConfigError, match=r"item\[2\]\.hold"):
        load_mission(_write(tmp_path, text))
    with pytest.raises(ConfigError, match="'item'"):
        mission_from_dict({"start": [0.0, 0.0, 0.0]}, "x.toml")
    with pytest.raises(ConfigError, match="'item'"):
        mission_from_dict({"start": [0.0, 0.0, 0.0], "item": []}, "x.toml")
    with pytest.raises(ConfigError, match=r"x\.toml.*item\[0\]"):
        mission_from_dict({"start": [0.0, 0.0, 0.0], "item": [3]}, "x.toml")


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="nope.toml"):
        load_mission(tmp_path / "nope.toml")
