"""Figures like the paper's Figures 2-6 (matplotlib, Agg backend), as PNG, SVG or PDF.

Figures 2-4: motor speeds, motor torques and per-motor electric power of the nominal motion
(test case 1); Figure 5: the energy-optimal (trapezoidal) tool angles over time; Figure 6:
power drawn by the nominal vs the energy-optimal motion. The same set is drawn for test case 2
with the suffix ``_tc2``.

Every joint's curve has its own colour, dash pattern and marker, the markers staggered along
time, and a legend entry that names the curves it coincides with: in test case 1 motor 1's
speed equals motor 5's, and a plain line of one would hide the other. Titles are two lines
(the figure's subject, then the test case) so that they fit the figure's width.
"""

from __future__ import annotations

import concurrent.futures
import io
import os
import time

import numpy as np

from jaxenergy.results import atomic_write
from jaxenergy.task import ANGLES

FIGURES = {
    "fig2_motor_speed": "Motor speed, nominal tool orientation",
    "fig3_motor_torque": "Motor torque, nominal tool orientation",
    "fig4_motor_power": "Motor electric power, nominal tool orientation",
    "fig5_optimal_tool_angles": "Energy-optimal tool orientation: trapezoidal pitch and yaw",
    "fig6_power_nominal_vs_optimal": "Absorbed electric power: nominal vs energy-optimal (trapezoidal)",
}

FORMATS = ("png", "svg", "pdf")
"""File formats of :func:`paper_figures` (raster PNG at 100 dpi; SVG and PDF are vector)."""

# One dash pattern and one marker per joint (cycled beyond six joints).
LINESTYLES = ("-", "--", "-.", ":", (0, (6, 2, 1, 2, 1, 2)), (0, (9, 3)))
MARKERS = ("o", "s", "^", "v", "D", "x")
MARKS_PER_CURVE = 8
# Two curves closer than this fraction of the plot's data range everywhere are drawn on top of
# each other (under a line width at the figure's size): their legend entries say so.
COINCIDENT = 5e-3


def _plt():
    """``matplotlib.pyplot`` on the Agg backend. Imported on first use, not at module level:
    the backend must be chosen before pyplot is imported, and the import (~0.3 s) is kept
    out of every command that draws nothing (the CLI imports this module via reproduce)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str, fmt: str) -> None:
    """``fig`` as ``fmt`` written atomically; no time stamp in SVG/PDF (same figure, same bytes)."""
    plt = _plt()
    buf = io.BytesIO()
    metadata = {"png": None, "svg": {"Date": None}, "pdf": {"CreationDate": None, "ModDate": None}}[fmt]
    with plt.rc_context({"svg.hashsalt": "jaxenergy"}):
        fig.savefig(buf, format=fmt, dpi=100, metadata=metadata)
    atomic_write(path, buf.getvalue(), mode="wb")


def coincident_curves(y: np.ndarray, tol: float = COINCIDENT) -> list[list[int]]:
    """For each column of ``y`` (N, n), the other columns it coincides with on a plot.

    Two columns coincide when they differ by at most ``tol`` times the data range of ``y``
    at every sample.
    """
    y = np.asarray(y, dtype=float)
    span = float(np.nanmax(y) - np.nanmin(y)) if y.size else 0.0
    limit = tol * span
    n = y.shape[1]
    return [[k for k in range(n) if k != j and np.nanmax(np.abs(y[:, j] - y[:, k])) <= limit] for j in range(n)]


def _joint_lines(ax, t, y, label):
    n = y.shape[1]
    step = max(len(t) // MARKS_PER_CURVE, 1)
    same = coincident_curves(y)
    for j in range(n):
        name = f"{label} {j + 1}"
        if same[j]:
            name += " (= " + ", ".join(f"{label} {k + 1}" for k in same[j]) + ")"
        ax.plot(t, y[:, j], label=name, linestyle=LINESTYLES[j % len(LINESTYLES)],
                marker=MARKERS[j % len(MARKERS)], markersize=4, markevery=((j * step) // n, step))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)


def _title(ax, name: str, case: str) -> None:
    ax.set_title(f"{FIGURES[name]}\n({case})", fontsize=11)


def draw_figures(series: dict) -> dict:
    """The figures of each test case in ``series`` as matplotlib figures (not written).

    Args:
      series: case -> dict with ``nominal_*`` and ``optimal_*`` arrays of
        :meth:`jaxenergy.batch.Evaluator.series`.

    Returns:
      file stem (e.g. ``fig2_motor_speed``, ``fig2_motor_speed_tc2``) -> ``Figure``; the
      caller closes them (``matplotlib.pyplot.close``).
    """
    plt = _plt()
    figs = {}
    for case, d in series.items():
        suffix = "" if case == "paper-tc1" else "_" + case.replace("paper-", "")
        t = d["nominal_t"]
        specs = [
            ("fig2_motor_speed", d["nominal_motor_speed"], "motor speed [rad/s]", "motor"),
            ("fig3_motor_torque", d["nominal_tau_m"], "motor torque [Nm]", "motor"),
            ("fig4_motor_power", d["nominal_power"], "electric power [W]", "motor"),
        ]
        for name, y, ylabel, label in specs:
            fig, ax = plt.subplots(figsize=(7, 4.3))
            _joint_lines(ax, t, np.asarray(y), label)
            ax.set_xlabel("time [s]")
            ax.set_ylabel(ylabel)
            _title(ax, name, case)
            fig.tight_layout()
            figs[name + suffix] = fig
        # Figure 5: optimal tool angles, one panel per angle that varies
        rpy = d["optimal_rpy"]
        nominal = d["nominal_rpy"]
        moving = [i for i in range(3) if np.ptp(rpy[:, i]) > 0 or np.any(rpy[:, i] != nominal[:, i])] or [1]
        fig, axes = plt.subplots(len(moving), 1, figsize=(7, 2.5 + 1.6 * len(moving)), sharex=True, squeeze=False)
        for ax, i in zip(axes[:, 0], moving):
            ax.plot(t, rpy[:, i], label=f"{ANGLES[i]}, energy-optimal")
            ax.plot(t, nominal[:, i], "--", label=f"{ANGLES[i]}, nominal")
            ax.set_ylabel(f"{ANGLES[i]} [rad]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("time [s]")
        _title(axes[0, 0], "fig5_optimal_tool_angles", case)
        fig.tight_layout()
        figs["fig5_optimal_tool_angles" + suffix] = fig
        # Figure 6: drawn power, nominal vs optimal
        fig, ax = plt.subplots(figsize=(7, 4.3))
        h = t[1] - t[0]
        for key, lab, style in (("nominal", "nominal", "-"), ("optimal", "energy-optimal (trapezoidal)", "--")):
            p = d[f"{key}_drawn"]
            e = h * (p.sum() - 0.5 * (p[0] + p[-1]))
            ax.plot(t, p, style, label=f"{lab}: {e:.2f} J")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("power drawn [W]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        _title(ax, "fig6_power_nominal_vs_optimal", case)
        fig.tight_layout()
        figs["fig6_power_nominal_vs_optimal" + suffix] = fig
    return figs


def paper_figures(series: dict, out: str, fmt: str = "png") -> list:
    """Write the figures of each test case in ``series`` (see :func:`jaxenergy.paper.reproduce`).

    Args:
      series: case -> dict with ``nominal_*`` and ``optimal_*`` arrays of
        :meth:`jaxenergy.batch.Evaluator.series`.
      out: folder.
      fmt: file format, one of :data:`FORMATS` (the file's extension).

    Returns:
      the paths written.
    """
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    plt = _plt()
    figs = draw_figures(series)
    paths = []
    try:
        for stem, fig in figs.items():
            path = os.path.join(out, f"{stem}.{fmt}")
            _save(fig, path, fmt)
            paths.append(path)
    finally:
        for fig in figs.values():
            plt.close(fig)
    return paths


class BackgroundFigures:
    """:func:`paper_figures` in one background thread (each :meth:`add` in turn), so that the
    drawing runs while the caller waits on XLA, MuJoCo or the disk (matplotlib holds the GIL
    only while it runs Python). The thread imports matplotlib first. :meth:`result` waits for
    every figure and raises what the drawing raised."""

    def __init__(self, out: str, fmt: str = "png"):
        if fmt not in FORMATS:
            raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
        self.out, self.fmt = out, fmt
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="jaxenergy-figures")
        self._jobs = [self._pool.submit(self._timed, _plt)]

    @staticmethod
    def _timed(fn, *args):
        t0 = time.perf_counter()
        return fn(*args), time.perf_counter() - t0

    def add(self, series: dict) -> None:
        """Queue the figures of the cases in ``series`` (as :func:`paper_figures`)."""
        self._jobs.append(self._pool.submit(self._timed, paper_figures, series, self.out, self.fmt))

    def done(self) -> bool:
        """Whether every queued figure is written."""
        return all(j.done() for j in self._jobs)

    def result(self) -> tuple[list, float]:
        """(the paths written, in the order queued; the thread's wall time [s], the matplotlib
        import included), once every figure is written; the thread then ends."""
        try:
            done = [j.result() for j in self._jobs]
        finally:
            self._pool.shutdown(wait=True)
        return [p for paths, _ in done[1:] for p in paths], sum(dt for _, dt in done)


__all__ = ["FIGURES", "FORMATS", "coincident_curves", "draw_figures", "paper_figures", "BackgroundFigures"]
