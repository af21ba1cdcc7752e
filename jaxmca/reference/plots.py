"""PNG plots of cue logs."""

from __future__ import annotations

import os

import numpy as np

from jaxmca.reference.cuelog import CUE_COLUMNS, CueLog


def plot_cues(log: CueLog, path, reference: CueLog | None = None) -> None:
    """PNG of the six cue channels over time (and a reference drawn beneath, if given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(6, 1, figsize=(11, 11), sharex=True)
    units = ["m/s^2"] * 3 + ["deg/s"] * 3
    for i, ax in enumerate(axes):
        scale = 1.0 if i < 3 else 180.0 / np.pi
        if reference is not None:
            ax.plot(reference.time_s, reference.cues[:, i] * scale, color="0.6", lw=1.2, label="reference")
        ax.plot(log.time_s, log.cues[:, i] * scale, lw=0.9, label=log.name or "log")
        ax.set_ylabel(f"{CUE_COLUMNS[i]} ({units[i]})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{log.name}: specific force and angular velocity at the head (vehicle frame)")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(path))), exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)

