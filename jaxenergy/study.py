"""Files and progress of the long studies (``experiments/sweep_*.py``, ``experiments/sensitivity.py``).

* CSV tables written atomically (:func:`write_csv`, through :func:`jaxenergy.results.atomic_write`)
  and read back (:func:`read_csv`).
* :class:`ChunkStore`: a study split into numbered chunks, one CSV file each, written when the
  chunk is finished; a rerun finds the finished chunks on disk and skips them (resume after
  an interruption), and :meth:`ChunkStore.rows` gathers them in order.
* :func:`progress_bar`: a tqdm bar with rate and ETA on a terminal, silent otherwise.
* :func:`save_figure`: a matplotlib figure written atomically as PNG.
* :data:`RESULT_COLUMNS` and :func:`result_row`: one task of a
  :class:`jaxenergy.sweep.SweepResult` as a CSV row; :func:`plot_saving`: saving and energies
  against a swept quantity, one line per family.
* :func:`sweep_variants`: the chunked loop of the one-quantity sweeps (bounds, duration).
"""

from __future__ import annotations

import csv
import io
import os
import sys

import numpy as np
from tqdm import tqdm

from jaxenergy.errors import JaxEnergyError
from jaxenergy.results import atomic_write


def write_csv(path, rows: list, columns: list) -> None:
    """``rows`` (dicts) as a CSV table with header ``columns``, written atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n", extrasaction="raise")
    writer.writeheader()
    for r in rows:
        writer.writerow(r)
    atomic_write(path, buf.getvalue())


def read_csv(path) -> list:
    """The rows of a CSV table (dicts of strings)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


class ChunkStore:
    """Numbered chunks of a study's rows, one CSV each in ``folder`` (``chunk_00000.csv`` ...).

    Args:
      folder: where the chunk files live (created).
      columns: the CSV header every chunk has.
    """

    def __init__(self, folder, columns: list):
        self.folder = str(folder)
        self.columns = list(columns)
        os.makedirs(self.folder, exist_ok=True)

    def path(self, index: int) -> str:
        return os.path.join(self.folder, f"chunk_{index:05d}.csv")

    def done(self, index: int, rows: int) -> bool:
        """Chunk ``index`` is on disk, with this header and ``rows`` rows (else it is redone)."""
        p = self.path(index)
        if not os.path.exists(p):
            return False
        try:
            with open(p, newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                return reader.fieldnames == self.columns and sum(1 for _ in reader) == rows
        except (OSError, csv.Error, UnicodeDecodeError):
            return False

    def save(self, index: int, rows: list) -> None:
        write_csv(self.path(index), rows, self.columns)

    def rows(self, count: int) -> list:
        """The rows of chunks 0 .. count-1, in order; every one must be finished."""
        out = []
        for i in range(count):
            if not os.path.exists(self.path(i)):
                raise JaxEnergyError(f"chunk {i} of {count} missing in {self.folder}: expected every chunk done "
                                     "(rerun the study to finish it)")
            out += read_csv(self.path(i))
        return out


def progress_bar(total: int, desc: str, unit: str, stream=None):
    """A tqdm bar (count, rate, ETA) on a terminal; disabled when ``stream`` (stderr) is not one."""
    stream = sys.stderr if stream is None else stream
    return tqdm(total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True,
                disable=not (hasattr(stream, "isatty") and stream.isatty()))


def save_figure(fig, path, dpi: int = 130) -> None:
    """A matplotlib figure as PNG at ``path``, written atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write(path, buf.getvalue(), mode="wb")


def quick_optimizer():
    """The reduced optimiser of every study's ``--quick`` mode (the test suite's runs): one set of
    shapes, so that the quick runs of one test session share their compiled kernels."""
    from jaxenergy.optimizer import OptimizerOptions

    return OptimizerOptions(candidates=16, candidates_4=16, n_starts=2, steps=2, screen_samples=16)


QUICK_BATCH = 3   # tasks per compiled call in the quick modes (same reason)

RESULT_COLUMNS = ["family", "nominal_J", "optimal_J", "saving_percent", "feasible", "nominal_feasible",
                  "peak_joint_speed", "min_manipulability", "winner", "params", "status", "reason"]


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}"
    return str(v)


def result_row(result, j: int) -> dict:
    """Task ``j`` of a :class:`jaxenergy.sweep.SweepResult` as strings under :data:`RESULT_COLUMNS`
    (``feasible`` columns empty for a skipped task; ``params`` joined by ``;``)."""
    ok = result.status[j] == "ok"
    row = {"family": result.kind, "nominal_J": _fmt(result.nominal_energy[j]), "optimal_J": _fmt(result.energy[j]),
           "saving_percent": _fmt(result.saving_percent[j]),
           "feasible": _fmt(result.feasible[j]) if ok else "", "nominal_feasible": _fmt(result.nominal_feasible[j]),
           "peak_joint_speed": _fmt(result.peak_joint_speed[j]), "min_manipulability": _fmt(result.min_manipulability[j]),
           "winner": str(result.winner[j]), "params": ";".join(f"{x:.10g}" for x in result.params[j]),
           "status": str(result.status[j]), "reason": str(result.reason[j])}
    return row


def sweep_variants(out_dir, columns: list, cases, families, values, make_task, describe, opt, batch: int,
                   desc: str):
    """Optimise every (test case, family) over task variants: the loop of the one-quantity sweeps.

    Part ``k`` of ``[(case, family) for case in cases for family in families]`` is one
    :class:`ChunkStore` chunk in ``out_dir/chunks``: the tasks ``make_task(task, v)`` for every
    ``v`` of ``values`` (``task`` resolved from ``case`` by :func:`jaxenergy.taskfile.resolve_task`),
    optimised at once by :func:`jaxenergy.sweep.optimize_tasks` (``opt``, ``batch`` tasks per
    compiled call) and saved as rows ``{"task": case, **describe(v, variant), **result_row(...)}``
    under ``columns``. A finished part is skipped. Returns (all rows in order, tasks computed in
    this run, wall seconds).
    """
    import time

    from jaxenergy.sweep import optimize_tasks
    from jaxenergy.taskfile import resolve_task

    store = ChunkStore(os.path.join(out_dir, "chunks"), columns)
    parts = [(c, f) for c in cases for f in families]
    values = list(values)
    t0 = time.perf_counter()
    bar = progress_bar(len(parts) * len(values), desc, "task")
    computed = 0
    for k, (case, family) in enumerate(parts):
        if not store.done(k, len(values)):
            tasks = [make_task(resolve_task(case), v) for v in values]
            res = optimize_tasks(tasks, family, opt=opt, chunk=batch)
            store.save(k, [dict(task=case, **describe(v, t), **result_row(res, j))
                           for j, (v, t) in enumerate(zip(values, tasks))])
            computed += len(tasks)
        bar.update(len(values))
    bar.close()
    return store.rows(len(parts)), computed, time.perf_counter() - t0


def plot_saving(rows, x_key: str, xlabel: str, path, title: str, group_key: str = "task") -> None:
    """Saving [%] (top) and energies [J] (bottom) against ``x_key``, one column per ``group_key`` value
    and one line per family; a hollow marker: the optimum violates a speed/torque limit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(r[group_key] for r in rows))
    fig, axes = plt.subplots(2, len(groups), figsize=(5.5 * len(groups), 7), squeeze=False, sharex="col")
    for c, g in enumerate(groups):
        mine = [r for r in rows if r[group_key] == g]
        for k, fam in enumerate(dict.fromkeys(r["family"] for r in mine)):
            pts = sorted((float(r[x_key]), r) for r in mine if r["family"] == fam and r["status"] == "ok")
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            sav = np.array([float(p[1]["saving_percent"]) for p in pts])
            opt = np.array([float(p[1]["optimal_J"]) for p in pts])
            feas = np.array([p[1]["feasible"] == "True" for p in pts])
            line, = axes[0, c].plot(x, sav, "-", label=fam)
            axes[0, c].plot(x[feas], sav[feas], "o", color=line.get_color())
            axes[0, c].plot(x[~feas], sav[~feas], "o", mfc="none", color=line.get_color())
            axes[1, c].plot(x, opt, "-", color=line.get_color(), label=f"{fam} optimum")
            if k == 0:
                nom = np.array([float(p[1]["nominal_J"]) for p in pts])
                axes[1, c].plot(x, nom, "k--", label="nominal")
        axes[0, c].set_title(str(g), fontsize=10)
        axes[0, c].set_ylabel("saving [%]")
        axes[1, c].set_ylabel("energy [J]")
        axes[1, c].set_xlabel(xlabel)
        axes[0, c].grid(alpha=0.3)
        axes[1, c].grid(alpha=0.3)
        axes[0, c].legend(fontsize=7)
        axes[1, c].legend(fontsize=7)
    fig.suptitle(title + " (hollow: the optimum exceeds a speed or torque limit)", fontsize=10)
    save_figure(fig, path)
    plt.close(fig)


__all__ = ["quick_optimizer", "QUICK_BATCH", "write_csv", "read_csv", "ChunkStore", "progress_bar", "save_figure", "RESULT_COLUMNS", "result_row",
           "plot_saving"]
