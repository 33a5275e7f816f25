"""PNG figures of a report, after the paper's Figs 8-14 (matplotlib, no display needed)."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def all_figures(runs, out_dir) -> list:
    from .report import response_sweeps
    made = []
    made.append(_tilt_ranges(runs, out_dir / "fig8_tilt_range.png"))
    made.append(_spectra(runs, out_dir / "fig9_10_spectra.png"))
    params = runs[0].get("parameters")
    if params:      # no recorded parameters (a real vehicle): nothing to draw that would be this vehicle's
        made.append(_regions(runs, out_dir / "fig11_14_parameter_regions.png"))
        made.append(_responses(response_sweeps(params.get("plant"), params.get("controller")),
                               out_dir / "fig12_13_response.png"))
    return [str(p) for p in made if p]


def _tilt_ranges(runs, path):
    conds = sorted({r["scenario"] for r in runs if r["scenario"]})
    if not conds:
        return None
    frame = [np.mean([r["sources"][r["main_source"]]["tilt_range_deg"] for r in runs if r["scenario"] == c])
             for c in conds]
    rider = [np.mean([r["sources"].get("rider", {}).get("tilt_range_deg", math.nan) for r in runs
                      if r["scenario"] == c]) for c in conds]
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(len(conds))
    ax.bar(x - 0.2, frame, 0.4, label="dicycle frame")
    ax.bar(x + 0.2, rider, 0.4, label="subject (rider)")
    ax.set_xticks(x, conds, rotation=15)
    ax.set_ylabel("tilt range [deg]")
    ax.set_title("Tilt range of subject and frame per condition (cf. Fig 8)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _spectra(runs, path):
    fig, ax = plt.subplots(figsize=(8, 4))
    shown = 0
    for r in runs:
        spec = r["sources"][r["main_source"]].get("spectrum")
        if spec and r["scenario"] in ("forward_bump", "backward_bump", "rapid_stop") and shown < 6:
            ax.semilogy(spec["freqs"], np.maximum(spec["power"], 1e-16),
                        label=f"{r['subject']} {r['scenario']} r{r['repeat']}")
            shown += 1
    if not shown:
        for r in runs[:3]:
            spec = r["sources"][r["main_source"]].get("spectrum")
            if spec:
                ax.semilogy(spec["freqs"], np.maximum(spec["power"], 1e-16), label=str(r["bag"])[-40:])
    for f in (0.881, 1.076, 1.174):
        ax.axvline(f, color="grey", lw=0.8, ls="--")
    ax.set_xlim(0, 5)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("tilt PSD [rad^2/Hz]")
    ax.set_title("Tilt spectra (Welch, Hann); dashed: the paper's swing frequencies (cf. Figs 9-10)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _regions(runs, path):
    fig, (ax, *sweep_axes) = plt.subplots(1, 4, figsize=(18, 4.5))
    drawn = 0
    for r in runs:
        reg = r.get("inverse_region")
        if not reg or drawn >= 10:
            continue
        k1 = np.array([np.nan if v is None else v for v in reg["k1_prime"]], dtype=float)
        ax.plot(reg["k3_prime"], k1, label=f"{r['subject']} {r['scenario']}: {reg['swing_hz']:.2f} Hz, "
                                           f"theta_dot0 {reg['theta_dot0']:.2f}")
        drawn += 1
    m = runs[0]["margins"]
    ax.plot([m["k3_prime"]], [m["k1_prime"]], "k*", ms=12, label="controller gains")
    ax.set_xlabel("k3' [N·m·s/rad]")
    ax.set_ylabel("k1' [N·m/rad]")
    ax.set_title("(k1', k3') giving the measured swing frequency")
    ax.legend(fontsize=6)
    from .report import bound_sweeps
    params = runs[0].get("parameters") or {}
    for sax, (name, sweep) in zip(sweep_axes, bound_sweeps(params.get("plant"), params.get("controller")).items()):
        sax.plot(sweep["x"], sweep["k1_bound"], "b-", label="k1' stability bound (k1' above)")
        sax.set_xlabel(sweep["label"])
        sax.set_ylabel("k1' [N·m/rad]", color="b")
        s2 = sax.twinx()
        s2.plot(sweep["x"], sweep["k3_bound"], "r--", label="k3' no-peak bound (k3' above)")
        s2.set_ylabel("k3' [N·m·s/rad]", color="r")
        sax.set_title(f"corrected bounds against {name}")
    fig.suptitle("Parameter regions (cf. Figs 11, 14): inverse problem and corrected eq 29/30 bounds")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _responses(sweeps, path):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, name, label in ((axes[0], "com_height", "COM height l / l_A"), (axes[1], "inertia", "own MOI I_p / I_p,A")):
        s = sweeps[name]
        ax.plot(s["scale"], s["peak_gain"], "b-")
        ax.set_xlabel(label)
        ax.set_ylabel("peak |theta / tau_human| [rad/(N·m)]", color="b")
        ax2 = ax.twinx()
        ax2.plot(s["scale"], s["peak_frequency_hz"], "r--")
        ax2.set_ylabel("peak frequency [Hz]", color="r")
    fig.suptitle("Response to the rider's torque against COM height and MOI (cf. Figs 12-13)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
