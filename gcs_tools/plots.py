"""PNG figures of a run, in the spirit of the paper's: positions against the reference, tracking
errors, attitude against its desired value, control inputs, rotor speeds, wrench and mass estimates,
and the 3D trajectory. matplotlib (the `plots` extra) is imported only here, with the Agg backend."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .report import RunLog, mission_window

__all__ = ["plot_run", "FIGURES"]

FIGURES = ("positions", "errors", "attitude", "control", "rotors", "estimator", "trajectory")


def _mpl():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - the plots extra is missing
        raise RuntimeError("plotting needs matplotlib: pip install 'quav-sitl[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _window(run: RunLog):
    t = run.errors["t"]
    t0, t1 = mission_window(run)
    m = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    return m, t[m] - t0


def plot_run(run: RunLog, out_dir: str | Path, title: str | None = None) -> list[Path]:
    """Write the figures to out_dir; returns their paths."""
    plt = _mpl()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m, t = _window(run)
    title = title or Path(run.path).parent.name or Path(run.path).name
    est, sp, err, ctl, wr = run.estimate, run.setpoint, run.errors, run.control, run.estimator
    written: list[Path] = []

    def save(fig, name: str) -> None:
        fig.suptitle(f"{title}: {name}")
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

    def against(wanted, actual, labels, unit: str, wanted_name: str):
        fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, (ax, lab) in enumerate(zip(axs, labels)):
            ax.plot(t, wanted[m, i], "k--", lw=1, label=wanted_name)
            ax.plot(t, actual[m, i], lw=1, label="vehicle")
            ax.set_ylabel(f"{lab} [{unit}]")
            ax.grid(alpha=0.3)
        axs[0].legend(loc="best")
        axs[-1].set_xlabel("mission time [s]")
        return fig

    save(against(sp["p"], est["p"], "xyz", "m", "reference"), "positions")

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, lab in enumerate("xyz"):
        axs[0].plot(t, err["pos"][m, i], lw=1, label=f"e_{lab}")
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        axs[1].plot(t, err["att"][m, i], lw=1, label=f"e_{lab}")
    axs[0].set_ylabel("position error [m]")
    axs[1].set_ylabel("attitude error [rad]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    axs[-1].set_xlabel("mission time [s]")
    save(fig, "errors")

    save(against(ctl["eta_d"], est["eta"], ("roll", "pitch", "yaw"), "rad", "desired"), "attitude")

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, ctl["thrust"][m], lw=1)
    axs[0].set_ylabel("u_T [N]")
    for i, lab in enumerate(("tau_roll", "tau_pitch", "tau_yaw")):
        axs[1].plot(t, ctl["tau"][m, i], lw=1, label=lab)
    axs[1].set_ylabel("torque [N m]")
    axs[1].legend(loc="best")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("mission time [s]")
    save(fig, "control")

    fig, ax = plt.subplots(figsize=(9, 4))
    for i in range(4):
        ax.plot(t, ctl["omega"][m, i], lw=1, label=f"rotor {i + 1}")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.set_xlabel("mission time [s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    save(fig, "rotors")

    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, lab in enumerate("xyz"):
        axs[0].plot(t, wr["f_e"][m, i], lw=1, label=f"f_{lab}")
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        axs[1].plot(t, wr["tau_e"][m, i], lw=1, label=f"tau_{lab}")
    axs[2].plot(t, wr["mass"][m], lw=1)
    axs[0].set_ylabel("f_e [N]")
    axs[1].set_ylabel("tau_e [N m]")
    axs[2].set_ylabel("mass [kg]")
    for ax in axs[:2]:
        ax.legend(loc="best")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("mission time [s]")
    save(fig, "estimator")

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ref, p = sp["p"][m], est["p"][m]
    ax.plot(ref[:, 1], ref[:, 0], -ref[:, 2], "k--", lw=1, label="reference")
    ax.plot(p[:, 1], p[:, 0], -p[:, 2], lw=1, label="vehicle")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_zlabel("up [m]")
    ax.legend(loc="best")
    save(fig, "trajectory")
    return written


def figure_is_png(path: str | Path) -> tuple[int, int]:
    """(width, height) of a PNG file, from its IHDR chunk; ValueError if it is not one."""
    data = Path(path).read_bytes()
    if len(data) < 33 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a PNG file")
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def nonblank_fraction(path: str | Path) -> float:
    """Fraction of pixels that are not the background colour (a figure with curves has many)."""
    plt = _mpl()
    img = plt.imread(str(path))
    rgb = img[..., :3]
    bg = rgb[0, 0]
    return float(np.mean(np.any(np.abs(rgb - bg) > 0.02, axis=-1)))
