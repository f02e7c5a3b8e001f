"""Saving figures: PNG through a temporary file and a rename (never a half-written image)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from svmpc.atomic_files import write_atomically  # noqa: E402


def save_figure_atomic(fig, path: Path, dpi: int = 130) -> None:
    """Save ``fig`` as a PNG at ``path`` atomically, then close it."""
    try:
        write_atomically(path, lambda temporary: fig.savefig(temporary, dpi=dpi, bbox_inches="tight",
                                                             format="png"), suffix=".png")
    finally:
        plt.close(fig)
