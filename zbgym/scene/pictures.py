"""A scene's samples as a figure: every probe's columns against time, one panel each."""
from __future__ import annotations

from pathlib import Path

import pandas as pd


def samples_figure(samples: pd.DataFrame, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [c for c in samples.columns if c != "time_s"]
    fig, axes = plt.subplots(len(columns), 1, figsize=(6, 1.8 * len(columns) + 0.6), sharex=True, squeeze=False)
    for ax, col in zip(axes[:, 0], columns):
        ax.plot(samples["time_s"], samples[col], lw=1.2)
        ax.set_ylabel(col, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
