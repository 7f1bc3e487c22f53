"""Files and progress of the long studies (``experiments/sweep_*.py``, ``experiments/sensitivity.py``).

* CSV tables written atomically (:func:`write_csv`, through :func:`jaxenergy.results.atomic_write`)
  and read back (:func:`read_csv`).
* :class:`ChunkStore`: a study split into numbered chunks, one CSV file each, written when the
  chunk is finished; a rerun finds the finished chunks on disk and skips them (resume after
  an interruption), and :meth:`ChunkStore.rows` gathers them in order.
* :func:`progress_bar`: a tqdm bar with rate and ETA on a terminal, silent otherwise.
* :func:`save_figure`: a matplotlib figure written atomically as PNG.
"""

from __future__ import annotations

import csv
import io
import os
import sys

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


__all__ = ["write_csv", "read_csv", "ChunkStore", "progress_bar", "save_figure"]
