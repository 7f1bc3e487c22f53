"""PNG figures like the paper's Figures 2-6 (matplotlib, Agg backend).

Figures 2-4: motor speeds, motor torques and per-motor electric power of the nominal motion
(test case 1); Figure 5: the energy-optimal (trapezoidal) tool angles over time; Figure 6:
power drawn by the nominal vs the energy-optimal motion. The same set is drawn for test case 2
with the suffix ``_tc2``.
"""

from __future__ import annotations

import io
import os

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


def _plt():
    """``matplotlib.pyplot`` on the Agg backend. Imported on first use, not at module level:
    the backend must be chosen before pyplot is imported, and the import (~0.3 s) is kept
    out of every command that draws nothing (the CLI imports this module via reproduce)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write(path, buf.getvalue(), mode="wb")


def _joint_lines(ax, t, y, label):
    for j in range(y.shape[1]):
        ax.plot(t, y[:, j], label=f"{label} {j + 1}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)


def paper_figures(series: dict, out: str) -> list:
    """Write the figures of each test case in ``series`` (see :func:`jaxenergy.reproduce.reproduce`).

    Args:
      series: case -> dict with ``nominal_*`` and ``optimal_*`` arrays of
        :meth:`jaxenergy.optimize.Evaluator.series`.
      out: folder.

    Returns:
      the paths written.
    """
    plt = _plt()
    paths = []
    for case, d in series.items():
        suffix = "" if case == "paper-tc1" else "_" + case.replace("paper-", "")
        t = d["nominal_t"]
        specs = [
            ("fig2_motor_speed", d["nominal_motor_speed"], "motor speed [rad/s]", "motor"),
            ("fig3_motor_torque", d["nominal_tau_m"], "motor torque [Nm]", "motor"),
            ("fig4_motor_power", d["nominal_power"], "electric power [W]", "motor"),
        ]
        for name, y, ylabel, label in specs:
            fig, ax = plt.subplots(figsize=(7, 4))
            _joint_lines(ax, t, y, label)
            ax.set_xlabel("time [s]")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{FIGURES[name]} ({case})")
            fig.tight_layout()
            path = os.path.join(out, name + suffix + ".png")
            _save(fig, path)
            plt.close(fig)
            paths.append(path)
        # Figure 5: optimal tool angles, one panel per angle that varies
        rpy = d["optimal_rpy"]
        nominal = d["nominal_rpy"]
        moving = [i for i in range(3) if np.ptp(rpy[:, i]) > 0 or np.any(rpy[:, i] != nominal[:, i])] or [1]
        fig, axes = plt.subplots(len(moving), 1, figsize=(7, 2.2 + 1.6 * len(moving)), sharex=True, squeeze=False)
        for ax, i in zip(axes[:, 0], moving):
            ax.plot(t, rpy[:, i], label=f"{ANGLES[i]}, energy-optimal")
            ax.plot(t, nominal[:, i], "--", label=f"{ANGLES[i]}, nominal")
            ax.set_ylabel(f"{ANGLES[i]} [rad]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].set_title(f"{FIGURES['fig5_optimal_tool_angles']} ({case})")
        fig.tight_layout()
        path = os.path.join(out, "fig5_optimal_tool_angles" + suffix + ".png")
        _save(fig, path)
        plt.close(fig)
        paths.append(path)
        # Figure 6: drawn power, nominal vs optimal
        fig, ax = plt.subplots(figsize=(7, 4))
        h = t[1] - t[0]
        for key, lab in (("nominal", "nominal"), ("optimal", "energy-optimal (trapezoidal)")):
            p = d[f"{key}_drawn"]
            e = h * (p.sum() - 0.5 * (p[0] + p[-1]))
            ax.plot(t, p, label=f"{lab}: {e:.2f} J")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("power drawn [W]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{FIGURES['fig6_power_nominal_vs_optimal']} ({case})")
        fig.tight_layout()
        path = os.path.join(out, "fig6_power_nominal_vs_optimal" + suffix + ".png")
        _save(fig, path)
        plt.close(fig)
        paths.append(path)
    return paths


__all__ = ["FIGURES", "paper_figures"]
