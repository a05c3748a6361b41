"""Human-readable rendering of a run summary."""
from __future__ import annotations

from .paper_results import compare


def format_summary(s: dict) -> str:
    lines = [f"scenario {s.get('scenario')}  inertia {s.get('inertia')}  duration {s.get('duration_s', 0):.1f} s"]
    for extra in ("transport", "sim_s", "wall_s"):
        if extra in s:
            lines[-1] += f"  {extra} {s[extra]}"
    sitl_truth = (s.get("truth") or {}).get("source") not in (None, "offline")
    head = "estimate-ref" if sitl_truth else ""          # two processes: the autopilot's claims
    lines.append(f"{head:14}{'x / roll':>12}{'y / pitch':>12}{'z / yaw':>12}")
    for group, unit in (("pos", "m"), ("vel", "m/s"), ("att", "rad")):
        lines.append(f"peak {group:<4}{unit:>5}" + "".join(f"{v:12.3e}" for v in s["peak"][group]))
        lines.append(f"rms  {group:<4}{unit:>5}" + "".join(f"{v:12.3e}" for v in s["rms"][group]))
    for group in ("pos", "att"):
        lines.append(f"peak>2s {group:<6}" + "".join(f"{v:12.3e}" for v in s["after_2s_peak"][group]))
    truth = s.get("truth") or {}
    if truth.get("judged") and truth.get("samples") and truth.get("source") != "offline":
        # the lines above are the autopilot's estimate minus its reference; these, the plant's truth
        lines.append(f"truth pos (plant - reference, {truth['source']}, {truth['samples']} samples):")
        lines.append(f"peak pos{'m':>6}" + "".join(f"{v:12.3e}" for v in truth["peak"]["pos"]))
        lines.append(f"rms  pos{'m':>6}" + "".join(f"{v:12.3e}" for v in truth["rms"]["pos"]))
    for f in (s.get("faults") or {}).get("faults", []):
        tr, est = f.get("truth_after_onset") or {}, (f.get("estimator") or {}).get("force") or {}
        line = f"fault {f['id']} ({f['kind']} {f['target']}) from {f['on_s']:.3f} s:"
        if tr.get("samples"):
            line += f" truth peak {tr['peak_m']:.3e} m rms {tr['rms_m']:.3e} m"
        if est:
            settle = "never" if est["settle_s"] is None else f"{est['settle_s']:.3f} s"
            line += f"; f_hat error peak {est['peak']:.3e} N, within 5 % after {settle}"
        lines.append(line)
    lines.append("thrust [N] %.4f .. %.4f   rotors [rad/s] %.2f .. %.2f" % (*s["thrust_n"], *s["rotor_rad_s"]))
    f = s["final"]
    lines.append("final f_e [N] " + " ".join(f"{v:.4f}" for v in f["f_e"]) + "   tau_e [N m] "
                 + " ".join(f"{v:.4f}" for v in f["tau_e"]) + f"   mass {f['mass_kg']:.4f} kg")
    rows = compare(s) if s.get("inertia") == "as-simulated" else []
    if rows:
        lines.append("vs the paper (as-simulated inertia):  ours / paper, <= 1.10 matches or beats")
        for name, ours, paper, ratio in rows:
            flag = "" if ratio <= 1.10 else "   <-- worse than the paper"
            lines.append(f"  {name:<20}{ours:12.3e}{paper:12.3e}{ratio:9.3f}{flag}")
    if "rotor_failure" in s:
        r = s["rotor_failure"]
        lines.append("rotor failure detection: " + ("no alarm" if r is None else
                     f"rotor {r['rotor']} named at {r['t']:.3f} s, loss {100 * r['loss']:.0f} %, action {r['action']}"))
    outcome = s.get("outcome")
    if outcome:
        lines.append(f"outcome: {outcome['name']} (exit {outcome['exit_code']}): {outcome['message']}")
    return "\n".join(lines)
