"""Figures of recorded runs in the style of the paper's Figure 2 (matplotlib, Agg backend; no display needed).

`write_figures(runs, out_dir, skip)` writes, for one run or overlaid for several:

- `accelerations.png`: body vertical acceleration at the leading end, centre and trailing end (%g) vs time;
- `deflections.png`: secondary suspension deflection, leading and trailing (mm) vs time;
- `forces.png`: actuator force, leading and trailing (kN) vs time;
- `acceleration_psd.png`: power spectral density of the three body accelerations ((m/s^2)^2/Hz) vs
  frequency (Hz), Welch's method on the part after the skipped transient.

One panel per signal, time in s on a shared axis, the skipped transient shaded, one colour per run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from railmpc_core.measurement import ACCELERATIONS, DEFLECTIONS  # noqa: E402
from railmpc_core.report import GRAVITY  # noqa: E402
from scipy import signal  # noqa: E402

ACC_ORDER = (("leading", 1), ("centre", 0), ("trailing", 2))  # panel title, column within ACCELERATIONS
ENDS = (("leading", 0), ("trailing", 1))
DPI = 120
PSD_MAX_HZ = 50.0


def _series(run: Any, kind: str) -> list[tuple[str, np.ndarray]]:
    if kind == "acc":
        acc = run.measurements[:, ACCELERATIONS]
        return [(f"{name} body acceleration (%g)", 100.0 * acc[:, i] / GRAVITY) for name, i in ACC_ORDER]
    if kind == "defl":
        defl = run.measurements[:, DEFLECTIONS]
        return [(f"{name} secondary deflection (mm)", 1e3 * defl[:, i]) for name, i in ENDS]
    return [(f"{name} actuator force (kN)", 1e-3 * run.forces[:, i]) for name, i in ENDS]


def _label(run: Any, runs: Sequence[Any]) -> str:
    labels = [r.label for r in runs]
    return f"{run.label} ({run.path.name})" if labels.count(run.label) > 1 else run.label


def time_series_figure(runs: Sequence[Any], kind: str, title: str, skip: float) -> Any:
    n_panels = 3 if kind == "acc" else 2
    fig, axes = plt.subplots(n_panels, 1, sharex=True, figsize=(8.0, 2.2 * n_panels + 0.6), squeeze=False)
    for run in runs:
        for ax, (ylabel, values) in zip(axes[:, 0], _series(run, kind), strict=True):
            ax.plot(run.time, values, linewidth=0.7, label=_label(run, runs))
            ax.set_ylabel(ylabel.replace(" (", "\n("), fontsize=8)
    for ax in axes[:, 0]:
        if skip > 0:
            ax.axvspan(0.0, skip, color="0.9", zorder=0, label=f"skipped transient ({skip:g} s)")
        ax.grid(True, linewidth=0.3)
        ax.tick_params(labelsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(title, fontsize=10)
    if len(runs) > 1 or skip > 0:
        axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def psd_figure(runs: Sequence[Any], skip: float) -> Any:
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8.0, 7.2), squeeze=False)
    for run in runs:
        start = int(np.searchsorted(run.time, skip - 0.5 * run.dt))  # as the analyser skips
        acc = run.measurements[start:, ACCELERATIONS]
        fs = 1.0 / run.dt
        nperseg = min(acc.shape[0], max(256, int(4 * fs)))  # ~0.25 Hz resolution
        for ax, (name, i) in zip(axes[:, 0], ACC_ORDER, strict=True):
            freq, pxx = signal.welch(acc[:, i], fs=fs, nperseg=nperseg)
            keep = (freq > 0) & (freq <= PSD_MAX_HZ)  # the ride band; the axis scales to it
            ax.loglog(freq[keep], pxx[keep], linewidth=0.8, label=_label(run, runs))
            ax.set_ylabel(f"{name} body acc. PSD\n((m/s²)²/Hz)", fontsize=8)
    for ax in axes[:, 0]:
        ax.grid(True, which="both", linewidth=0.3)
        ax.tick_params(labelsize=8)
        ax.set_xlim(0.1, PSD_MAX_HZ)
    axes[-1, 0].set_xlabel("frequency (Hz)")
    axes[0, 0].set_title(f"Body acceleration PSD (after {skip:g} s transient)", fontsize=10)
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def write_figures(runs: Sequence[Any], out_dir: Path, skip: float) -> list[Path]:
    """Write the four PNG files for `runs` (RunSeries of recorder.analyse) into `out_dir`; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {
        "accelerations.png": time_series_figure(runs, "acc", "Body vertical accelerations", skip),
        "deflections.png": time_series_figure(runs, "defl", "Secondary suspension deflections", skip),
        "forces.png": time_series_figure(runs, "force", "Actuator forces", skip),
        "acceleration_psd.png": psd_figure(runs, skip),
    }
    paths = []
    for name, fig in figures.items():
        path = out_dir / name
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        paths.append(path)
    return paths
