"""The paper's figure set, drawn from recordings with matplotlib (one PNG each).

- ``*_trajectory.png``   : trajectories against the reference (Fig. 8, 12)
- ``*_errors.png``       : x, y and heading errors (Fig. 7, 9), and below them the position
  error from the evaluation start on a log scale, the fault onset marked: the initial
  transient (metres) would flatten the after-fault differences (micrometres to
  millimetres) into flat lines
- ``*_commands.png``     : the velocity commands v and omega (Fig. 6, 10)
- ``*_fault_estimates.png``: fault estimates against the injected faults (Fig. 11),
  only when a recording has an observer and an injected fault
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wmr_hil.config.inputs import path_inside, safe_name
from wmr_hil.control.observer import wrap_pi
from wmr_hil.run.recording import load_recording


def _label(meta: dict, path: Path) -> str:
    c = meta.get("controller", {}).get("name")
    p = meta.get("plant", {}).get("link")
    return f"{c} ({p})" if c else path.stem


def _eval_start(meta: dict) -> float:
    ev = meta.get("scenario", {}).get("evaluation") or {}
    return float(ev.get("start_s", 0.0) or 0.0)


def _onset(meta: dict) -> float | None:
    obs = (meta.get("result") or {}).get("observer") or {}
    if obs.get("fault_onset_s") is not None:
        return float(obs["fault_onset_s"])
    starts = [f.get("start_s", 0.0) for f in meta.get("scenario", {}).get("faults") or []]
    return float(min(starts)) if starts else None


def position_error_panel(ax, runs: list, eval_start_s: float, onset_s: float | None) -> None:
    """|position error| of each run (label, meta, columns) from ``eval_start_s`` on, log y;
    the true pose where the recording has it (what the metrics score)."""
    floor = 1e-12  # log scale: an exact zero is drawn at the floor
    for label, _, c in runs:
        t = c["t_s"]
        x = c["x_true_m"] if "x_true_m" in c else c["x_m"]
        y = c["y_true_m"] if "y_true_m" in c else c["y_m"]
        keep = t >= eval_start_s
        e = np.hypot(c["ref_x_m"][keep] - x[keep], c["ref_y_m"][keep] - y[keep])
        ax.plot(t[keep], np.maximum(e, floor), label=label)
    if onset_s is not None and onset_s >= eval_start_s:
        ax.axvline(onset_s, color="k", ls=":", lw=1.0, label=f"fault onset {onset_s:g} s")
    ax.set_yscale("log")
    t_end = max((float(c["t_s"][-1]) for _, _, c in runs if len(c["t_s"])), default=eval_start_s + 1)
    ax.set_xlim(eval_start_s, max(t_end, eval_start_s + 1e-3))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(f"position error from the evaluation start ({eval_start_s:g} s), log scale")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")


def plot_recordings(paths: list[str | Path], out_dir: str | Path, prefix: str | None = None) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for p in paths:
        meta, cols = load_recording(p)
        runs.append((_label(meta, Path(p)), meta, cols))
    if not runs:
        raise ValueError("plot: no recordings given")
    if prefix is None:
        prefix = runs[0][1].get("scenario", {}).get("name", "run")
    title = prefix
    prefix = safe_name(prefix, "plot prefix")  # a scenario's name, made safe for a file name
    written: list[Path] = []

    def save(fig, name: str) -> None:
        path = path_inside(out, f"{prefix}_{name}.png", "plot")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # trajectories (Fig. 8, 12)
    fig, ax = plt.subplots(figsize=(6, 6))
    c0 = runs[0][2]
    ax.plot(c0["ref_x_m"], c0["ref_y_m"], "k--", lw=1.5, label="reference")
    for label, _, c in runs:
        ax.plot(c["x_m"], c["y_m"], lw=1.1, label=label)
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{title}: trajectory tracking"); ax.grid(True, alpha=0.3); ax.legend()
    save(fig, "trajectory")

    # errors (Fig. 7, 9)
    fig, axs = plt.subplots(4, 1, figsize=(8, 9.5), gridspec_kw={"height_ratios": [1, 1, 1, 1.4]})
    for a in axs[1:3]:
        a.sharex(axs[0])
    for label, _, c in runs:
        t = c["t_s"]
        axs[0].plot(t, c["ref_x_m"] - c["x_m"], label=label)
        axs[1].plot(t, c["ref_y_m"] - c["y_m"], label=label)
        axs[2].plot(t, np.vectorize(wrap_pi)(c["ref_theta_rad"] - c["theta_rad"]), label=label)
    for a, name in zip(axs, ("x error [m]", "y error [m]", "heading error [rad]")):
        a.set_ylabel(name); a.grid(True, alpha=0.3)
    axs[0].legend(); axs[2].set_xlabel("t [s]"); axs[0].set_title(f"{title}: tracking errors")
    position_error_panel(axs[3], runs, _eval_start(runs[0][1]), _onset(runs[0][1]))
    save(fig, "errors")

    # commands (Fig. 6, 10)
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for label, _, c in runs:
        axs[0].plot(c["t_s"], c["v_ref_mps"], label=label)
        axs[1].plot(c["t_s"], c["omega_ref_radps"], label=label)
    axs[0].set_ylabel("v command [m/s]"); axs[1].set_ylabel("omega command [rad/s]")
    for a in axs:
        a.grid(True, alpha=0.3)
    axs[0].legend(); axs[-1].set_xlabel("t [s]"); axs[0].set_title(f"{title}: velocity commands to the inner loop")
    save(fig, "commands")

    # fault estimates (Fig. 11)
    with_obs = [(l, m, c) for l, m, c in runs if m.get("controller", {}).get("observer")
                and (np.any(c["dv_true_mps"] != 0) or np.any(c["domega_true_radps"] != 0))]
    if with_obs:
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        l, _, c = with_obs[0]
        axs[0].plot(c["t_s"], c["dv_true_mps"], "k--", label="injected Δv")
        axs[1].plot(c["t_s"], c["domega_true_radps"], "k--", label="injected Δω")
        for l, _, c in with_obs:
            axs[0].plot(c["t_s"], c["dv_hat_mps"], label=f"estimate, {l}")
            axs[1].plot(c["t_s"], c["domega_hat_radps"], label=f"estimate, {l}")
        axs[0].set_ylabel("Δv [m/s]"); axs[1].set_ylabel("Δω [rad/s]")
        for a in axs:
            a.grid(True, alpha=0.3); a.legend()
        axs[-1].set_xlabel("t [s]"); axs[0].set_title(f"{title}: fault estimation")
        save(fig, "fault_estimates")
    return written
