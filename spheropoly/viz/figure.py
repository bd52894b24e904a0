"""Writing figures: one place that saves a matplotlib figure atomically."""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["save_figure"]


def save_figure(fig, path, dpi=130):
    """Save ``fig`` to ``path`` through a temporary file and a rename (a reader, or a killed
    writer, never sees half a picture), then close it; returns ``path``."""
    path = os.fspath(path)
    root, ext = os.path.splitext(path)
    tmp = root + ".tmp" + ext
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    os.replace(tmp, path)
    return path
