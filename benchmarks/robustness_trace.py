"""One failing run, recorded step by step: a step force along +x from the release of the paper mission,
estimator fed back, flown by gcs_tools.offline (the SITL's classes at 1 kHz, lockstep zero-order hold).
Prints the events (first saturation, reference clipping, the inner surface's growth, divergence) and a
compact summary; --plot writes the annotated figure (docs/robustness_trace.png).

    python benchmarks/robustness_trace.py                                  # paper and default, 0.1 N
    python benchmarks/robustness_trace.py --plot docs/robustness_trace.png
    python benchmarks/robustness_trace.py --profiles robust --duration 3   # the period-2 chatter
    python benchmarks/robustness_trace.py --profiles paper --set mixer.anti_windup=false
    python benchmarks/robustness_trace.py --profiles paper --set estimator.feedback=false
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs_tools.offline import build_run, fly  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_config.outcomes import OutcomeLimits  # noqa: E402
from quav_sitl_plant.scenario import Scenario  # noqa: E402
from quav_sitl_plant.wrench import ExternalWrench  # noqa: E402

#: the run-outcome monitor of gcs_tools.offline.fly would stop a diverging run at its first outcome (lost,
#: over-speed); this script records the divergence itself and stops at 2 m of x error, so the monitor only
#: stops a non-finite state
NO_OUTCOME_STOP = OutcomeLimits(position_error_m=1e9, attitude_rad=3.2, lost_s=1e9, over_speed_s=1e9)

COLUMNS = ("t", "ex", "theta", "theta_d", "theta_ref", "theta_dd", "tau_dem", "tau_del", "w1", "w2", "w3", "w4",
           "sat", "clipped", "sigma", "i_theta", "thrust")


def record(profile: str, force=(0.1, 0.0, 0.0), duration: float = 1.0, overrides: dict | None = None) -> dict:
    over = {**load_profile(profile), "estimator.feedback": True, **(overrides or {})}
    run = build_run(Scenario("push", "", "paper", None, ExternalWrench(force_world=force), {},
                             outcome=NO_OUTCOME_STOP), controller_overrides=over)
    rows: list = []

    def hook(t, s, ref, c, plant):
        rows.append((t, c.outer.error[0], c.eta[1], c.theta_d, c.eta_d[1], c.eta_dd_d[1], c.tau_demand[1], c.tau[1],
                     *c.omega_cmd, float(c.mixer.saturated), float(c.filter.clipped), c.inner.sigma[1],
                     c.inner.i_theta, c.mixer.delivered[0]))
        if not abs(c.outer.error[0]) < 2.0:           # gone: stop flying
            raise StopIteration

    outcome = None
    try:
        outcome = fly(run, duration=duration, on_step=hook)["outcome"]
    except StopIteration:
        pass
    if outcome is not None and outcome["name"] != "completed":
        print(f"note: {profile}: the outcome monitor stopped the run: {outcome['message']}")
    a = np.array(rows)
    return {name: a[:, i] for i, name in enumerate(COLUMNS)} | {"w_max": run.controller_cfg.omega_max,
                                                                "profile": profile, "force": force}


def events(r: dict) -> dict:
    t = r["t"]
    w = np.stack([r["w1"], r["w2"], r["w3"], r["w4"]])
    pinned = (w.min(axis=0) <= 1e-6) | (w.max(axis=0) >= r["w_max"] - 1e-6)

    def first(mask):
        i = np.flatnonzero(mask)
        return float(t[i[0]]) if len(i) else None

    ev = {"first saturation": first(r["sat"] > 0), "first rotor pinned": first(pinned),
          "first reference clip": first(np.diff(r["clipped"], prepend=0.0) > 0),
          "|sigma_theta| > 100": first(np.abs(r["sigma"]) > 100),
          "|theta_d| > 1 rad": first(np.abs(r["theta_d"]) > 1.0),
          "|x error| > 5 cm": first(np.abs(r["ex"]) > 0.05)}
    return ev


def summary(r: dict) -> None:
    t = r["t"]
    print(f"profile {r['profile']}, force {r['force']} N from the release, {t[-1] + 1e-3:.3f} s flown")
    for name, v in events(r).items():
        print(f"  {name:22s} " + ("never" if v is None else f"t = {v * 1e3:7.1f} ms"))
    k1 = min(1, len(t) - 1)
    print(f"  step 1: theta_d {r['theta_d'][k1]:+.4f} rad, theta_dd_d {r['theta_dd'][k1]:+.1f} rad/s2, "
          f"pitch torque demanded {r['tau_dem'][k1]:+.2f} N m, delivered {r['tau_del'][k1]:+.3f} N m, "
          f"rotors {', '.join(f'{r[c][k1]:.0f}' for c in ('w1', 'w2', 'w3', 'w4'))} rad/s")
    print(f"  peaks: |theta| {np.max(np.abs(r['theta'])):.4f} rad, |theta_d| {np.max(np.abs(r['theta_d'])):.3f} rad, "
          f"|tau demanded| {np.max(np.abs(r['tau_dem'])):.1f} N m, |tau delivered| {np.max(np.abs(r['tau_del'])):.3f} N m, "
          f"|sigma_theta| {np.max(np.abs(r['sigma'])):.1f}, |inner pitch integral| {np.max(np.abs(r['i_theta'])):.4f} rad s, "
          f"|x error| {np.max(np.abs(r['ex'])) * 100:.2f} cm")
    print(f"  saturated in {np.mean(r['sat']) * 100:.0f} % of the steps")
    zc = t[1:][np.diff(np.sign(r["theta"])) != 0]
    if len(zc) > 2:
        print(f"  pitch zero crossings [s]: {', '.join(f'{z:.3f}' for z in zc[:8])}")
    tail = t >= t[-1] - 0.5
    if tail.sum() > 10 and t[-1] > 1.5:
        sg = np.sign(r["tau_del"][tail])
        print(f"  last 0.5 s: pitch torque sign flips in {np.mean(sg[1:] != sg[:-1]) * 100:.0f} % of the steps, "
              f"mean |tau delivered| {np.mean(np.abs(r['tau_del'][tail])):.3f} N m, "
              f"thrust {r['thrust'][tail].min():.2f}..{r['thrust'][tail].max():.2f} N, "
              f"theta_d - theta {np.mean(r['theta_d'][tail] - r['theta'][tail]):+.3f} rad, "
              f"x error {np.mean(r['ex'][tail]) * 100:.2f} cm, "
              f"theta_d step to step {np.mean(np.abs(np.diff(r['theta_d'][tail]))):.1e} rad")


def plot(runs: list[dict], path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = 6
    fig, axes = plt.subplots(rows, len(runs), figsize=(6.2 * len(runs), 12.5), sharex="col", squeeze=False)
    for col, r in enumerate(runs):
        t = r["t"]
        ax = axes[:, col]
        ax[0].plot(t, r["theta_d"], label=r"$\theta_d$ (outer loop)", lw=1.2)
        ax[0].plot(t, r["theta_ref"], "--", label=r"reference to the inner loop", lw=1.0)
        ax[0].plot(t, r["theta"], label=r"$\theta$", lw=1.4, color="k")
        ax[0].set_ylabel("pitch [rad]")
        ax[1].plot(t, r["theta_dd"], lw=0.8, color="tab:purple")
        ax[1].set_ylabel(r"$\ddot\theta_d$ to inner [rad/s$^2$]")
        ax[2].plot(t, r["tau_dem"], lw=1.0, label="demanded", color="tab:red")
        ax[2].plot(t, r["tau_del"], lw=1.0, label="delivered (mixer)", color="tab:green")
        lim = 0.5 * 0.23 * 0.65 * 9.81
        ax[2].axhline(lim, color="gray", lw=0.6, ls=":")
        ax[2].axhline(-lim, color="gray", lw=0.6, ls=":")
        big = np.max(np.abs(r["tau_dem"])) > 5.0
        if big:
            ax[2].set_yscale("symlog", linthresh=1.0)
        ax[2].set_ylabel("pitch torque [N m]\n" + ("(symlog; " if big else "(") + "dotted: l m g/2)")
        for i, c in enumerate(("w1", "w2", "w3", "w4")):
            ax[3].plot(t, r[c], lw=0.9, label=f"rotor {i + 1}")
        ax[3].set_ylabel(r"rotor speed [rad/s]")
        ax[4].plot(t, r["sigma"], lw=1.0, color="tab:brown", label=r"$\sigma_\theta$")
        ax4b = ax[4].twinx()
        ax4b.plot(t, r["i_theta"], lw=0.9, color="tab:olive", ls="--", label=r"$\int e_\theta$")
        ax4b.set_ylabel(r"$\int e_\theta$ [rad s]", color="tab:olive")
        ax[4].set_ylabel(r"inner pitch $\sigma_\theta$")
        ax[5].plot(t, r["ex"] * 100, color="tab:blue", lw=1.2)
        ax[5].set_ylabel("x error [cm]")
        ax[5].set_xlabel("time since release [s]")
        ax[0].set_title(f"{r['profile']} profile: {r['force'][0]:g} N along +x, estimator fed back", fontsize=11)
        for a in ax:
            a.grid(alpha=0.3)
        ax[0].legend(fontsize=8, loc="best")
        ax[2].legend(fontsize=8, loc="lower left")
        ax[3].legend(fontsize=7, loc="center right", ncol=2)
        ax[4].legend(fontsize=8, loc="upper left")
        ax4b.legend(fontsize=8, loc="lower left")
        ev = events(r)
        if big:
            ax[2].annotate("demand 30-200 N m, delivered +-0.74 N m:\nthe inner loop is a relay", xy=(0.3, 0.3),
                           xycoords="axes fraction", fontsize=8)
        if np.max(np.abs(r["theta_dd"])) >= 29.9:
            ax[1].annotate(r"$\pm$30 rad/s$^2$ = max_acc clip (axis gives 9.8)", xy=(0.35, 0.75),
                           xycoords="axes fraction", fontsize=8)
        if ev["first saturation"] is None:
            clip = ev["first reference clip"]
            ax[3].annotate("no saturation, " + ("no clip" if clip is None else
                           f"reference limited from {clip * 1e3:.0f} ms"), xy=(0.4, 0.8), xycoords="axes fraction",
                           fontsize=9)
        marks = [("first saturation", "1st saturation\n(rotor 3 -> 0)", 3), ("|sigma_theta| > 100",
                 r"$|\sigma_\theta|$ > 100" + "\n(integral held)", 4), ("|theta_d| > 1 rad",
                 r"$|\theta_d|$ > 1 rad: diverged", 0), ("|x error| > 5 cm", "x error > 5 cm", 5)]
        for key, text, row in marks:
            te = ev[key]
            if te is None:
                continue
            for a in ax:
                a.axvline(te, color="0.4", lw=0.7, ls="--")
            ax[row].annotate(text, xy=(te, 0.92), xycoords=("data", "axes fraction"), xytext=(4, 0),
                             textcoords="offset points", fontsize=8, va="top",
                             bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.6", alpha=0.9))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def _parse_set(items) -> dict:
    out = {}
    for kv in items or ():
        k, v = kv.split("=", 1)
        try:
            out[k] = ast.literal_eval(v.replace("true", "True").replace("false", "False"))
        except (ValueError, SyntaxError):
            out[k] = v
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--profiles", nargs="+", default=["paper", "default"])
    ap.add_argument("--force", type=float, nargs=3, default=[0.1, 0.0, 0.0], metavar=("FX", "FY", "FZ"))
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="controller override (after the profile)")
    ap.add_argument("--plot", metavar="PNG")
    a = ap.parse_args(argv)
    runs = [record(p, tuple(a.force), a.duration, _parse_set(a.set)) for p in a.profiles]
    for r in runs:
        summary(r)
    if a.plot:
        plot(runs, a.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
