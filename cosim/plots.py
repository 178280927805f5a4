"""Plots for `gear-cosim simulate` and `gear-cosim demo`: TE and vibration like the paper's Figure 24.

matplotlib is imported lazily with the Agg backend (no display needed).

Example
-------
>>> import numpy as np, tempfile, os
>>> from cosim import plots
>>> t = np.arange(2000) / 1e4
>>> run = {"time_s": t, "te": np.sin(500 * t), "accel_time_s": t, "accel": np.cos(500 * t)}
>>> p = plots.plot_te_vibration({"healthy": run}, os.path.join(tempfile.mkdtemp(), "f.png"))
>>> p.is_file()
True
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np


def plot_formats() -> list[str]:
    """The file extensions (no dot) matplotlib can save a figure as, whatever the backend: its canvas's
    supported file types, less ``pgf`` when its TeX system (``rcParams["pgf.texsystem"]``, xelatex by
    default) is not on the PATH (saving would fail after the run)."""
    import shutil

    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase

    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    if shutil.which(matplotlib.rcParams["pgf.texsystem"]) is None:
        formats.remove("pgf")
    return formats


def check_plot_path(path: str | os.PathLike, option: str, others: Mapping[str, str | os.PathLike | None]) -> Path:
    """The plot file `path` (given as `option`) checked before any work: a ValueError in one line when
    it is the same file as one of `others` ({what: path} of the command's other outputs, e.g.
    ``{"--csv file": "k.csv"}``, None for one not given) or its extension is not a format matplotlib saves (`plot_formats`; the format is
    taken from the extension). Whether its folder can be written is `cosim.outpaths.check_output_file`'s."""
    p = Path(path)
    for other_option, other in others.items():
        if other is not None and Path(other).absolute().resolve() == p.absolute().resolve():
            raise ValueError(f"{option} {p} is also the {other_option}: give the plot a file of its own")
    formats = plot_formats()
    ext = p.suffix[1:].lower()
    if ext not in formats:
        got = f"got {p.name!r}" if ext else f"got {p.name!r} (no extension)"
        raise ValueError(f"{option} must end in a format matplotlib writes ({', '.join('.' + f for f in formats)}), "
                         f"{got}")
    return p


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def te_vibration_figure(runs: Mapping[str, Mapping[str, np.ndarray]], *, te_label: str = "TE",
                        accel_label: str = "acceleration (m/s²)", title: str | None = None,
                        window_s: float | None = None):
    """The matplotlib Figure of `plot_te_vibration` (same parameters), not yet saved. Titles wrap to
    the figure's width and the layout is constrained, so no title is clipped."""
    if not runs:
        raise ValueError("runs must hold at least one run")
    plt = _pyplot()
    n = len(runs)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.0), sharex="col", squeeze=False,
                             layout="constrained")
    for row, (label, r) in enumerate(runs.items()):
        t, te = np.asarray(r["time_s"]), np.asarray(r["te"])
        ta, a = np.asarray(r["accel_time_s"]), np.asarray(r["accel"])
        if window_s is not None:
            m, ma = t <= t[0] + window_s, ta <= ta[0] + window_s
            t, te, ta, a = t[m], te[m], ta[ma], a[ma]
        axes[row, 0].plot(ta, a, lw=0.6, color="tab:blue")
        axes[row, 1].plot(t, te, lw=0.6, color="tab:red")
        for col in (0, 1):
            axes[row, col].grid(alpha=0.3)
            axes[row, col].margins(x=0)
        axes[row, 0].set_ylabel(label, fontsize=10)
    axes[0, 0].set_title(f"(a) vibration: {accel_label}", fontsize=10, wrap=True)
    axes[0, 1].set_title(f"(b) transmission error: {te_label}", fontsize=10, wrap=True)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize=11, wrap=True)
    return fig


def plot_te_vibration(runs: Mapping[str, Mapping[str, np.ndarray]], path: str | Path, *,
                      te_label: str = "TE", accel_label: str = "acceleration (m/s²)",
                      title: str | None = None, window_s: float | None = None, dpi: int = 110) -> Path:
    """One row per run, two columns: (a) vibration acceleration, (b) transmission error (Figure 24).

    Parameters
    ----------
    runs : {label: {"time_s", "te", "accel_time_s", "accel"}}
        Arrays already in the units the labels say (e.g. TE in µm, acceleration in m/s²).
    path : the PNG to write (folders created).
    te_label, accel_label : y-axis labels, with units.
    title : figure title.
    window_s : plot only the first `window_s` seconds (default: all).
    """
    fig = te_vibration_figure(runs, te_label=te_label, accel_label=accel_label, title=title,
                              window_s=window_s)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)
    return path
