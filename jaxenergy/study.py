"""The runner, files and progress of the studies (``experiments/*.py``).

:func:`run` is every study's ``main`` (arguments validated before any work, one line and exit 2
for a bad one, exit 130 on Ctrl-C); :class:`ChunkStore` keeps a study's rows in chunk files keyed
by its whole configuration (:func:`config_key`), validated before a rerun trusts them; the
headline rows and tables (:func:`result_row`, :func:`headline`, :func:`optimum_point`), CSV,
progress and figure helpers, and :func:`sweep_variants`, the loop of the one-quantity sweeps.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import logging
import os
import sys

import numpy as np
from tqdm import tqdm

from jaxenergy import __version__
from jaxenergy.cli import check_output_path, int_argument
from jaxenergy.errors import JaxEnergyError
from jaxenergy.paper import code_fingerprint, read_json_file
from jaxenergy.results import atomic_write, dumps_json, schema_problems

log = logging.getLogger(__name__)

EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


class StudyParser(argparse.ArgumentParser):
    """argparse with one-line errors (``<script>: error: ...``) and exit status 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (``0`` is an error, never a default)."""
    return int_argument(text, 1, "a positive integer")


def check_family(name: str) -> str:
    """A registered profile family (raises the one-line error naming every family)."""
    from jaxenergy.profiles import get_profile

    get_profile(name)
    return name


def check_task(spec: str):
    """The task a user names (built-in or TOML file), validated."""
    from jaxenergy.taskfile import resolve_task

    return resolve_task(spec)


def check_robots(text: str) -> tuple:
    """``ur5,ur10e`` -> ``("ur5", "ur10e")``, every name a built-in robot."""
    from jaxenergy.robots import ROBOTS

    names = tuple(x.strip() for x in text.split(","))
    for name in names:
        if name.lower() not in ROBOTS:
            raise JaxEnergyError(f"robot {name!r} in --robots {text!r}: expected built-in robots "
                                 f"({', '.join(ROBOTS)}), comma-separated")
    return tuple(n.lower() for n in names)


def add_tool_argument(parser: argparse.ArgumentParser) -> None:
    """The studies' ``--tool FILE`` (a TOML file with a ``[tool]`` table, as ``evaluate --tool``):
    :func:`run` loads and validates it before any work into ``args.tool_obj`` (None without it)."""
    parser.add_argument("--tool", default=None, metavar="FILE",
                        help="TOML file with a [tool] table (tcp, payload, payload_com, payload_inertia) carried by "
                             "every arm of the study (default: the bare flange)")


def tool_robot(robot, args):
    """``robot`` (None: :func:`jaxenergy.robot.default_robot`) carrying the study's tool
    (:func:`jaxenergy.tool.with_tool`); ``robot`` unchanged without one."""
    from jaxenergy.robot import default_robot
    from jaxenergy.tool import with_tool

    tool = getattr(args, "tool_obj", None)
    return robot if tool is None else with_tool(default_robot(robot), tool)


def tool_record(args):
    """The study's tool as the ``[tool]`` keys (:func:`jaxenergy.tool.tool_to_dict`), None without
    one: what a study's results and configuration key record."""
    from jaxenergy.tool import tool_to_dict

    tool = getattr(args, "tool_obj", None)
    return None if tool is None else tool_to_dict(tool)


def run(parser: argparse.ArgumentParser, argv, work, check=None):
    """The ``main`` of a study script.

    Parses ``argv`` (argparse errors and ``--help`` return their status), switches on the
    numerical setup (the CPU XLA flags, float64, the compilation cache), loads ``args.tool``
    (:func:`add_tool_argument`) into ``args.tool_obj``, runs ``check(args)`` (raises
    :class:`~jaxenergy.errors.JaxEnergyError` for a bad value) and checks that ``args.out`` can
    be written as a folder, all before any work; then returns ``work(args)``.

    Returns:
      what ``work`` returns (0 when it returns None); 2 for a bad argument (one line on
      stderr); 130 on Ctrl-C (one line, no traceback; the finished chunks stay on disk).
    """
    from jaxenergy.config import enable_x64, set_cpu_xla_flags

    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    set_cpu_xla_flags()
    enable_x64()
    try:
        if hasattr(args, "tool"):
            from jaxenergy.taskfile import load_tool

            args.tool_obj = None if args.tool is None else load_tool(args.tool)
        if check is not None:
            check(args)
        if getattr(args, "out", None) is not None:
            check_output_path(args.out, folder=True)
    except JaxEnergyError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    from jaxenergy.optimizer import enable_compilation_cache

    enable_compilation_cache()
    try:
        result = work(args)
    except KeyboardInterrupt:
        where = f"; the finished chunks stay in {args.out} (rerun the same command to resume)" \
            if getattr(args, "out", None) else ""
        print(f"{parser.prog}: interrupted{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except JaxEnergyError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    return 0 if result is None else result


def command_line(script: str, argv) -> str:
    """The command that ran a study (for its summary)."""
    return f"python experiments/{script} " + " ".join(sys.argv[1:] if argv is None else argv)


def config_key(study: str, config: dict) -> str:
    """Hash of a study's whole configuration (tasks, families, seed, options, chunking), the
    package version and the code (:func:`jaxenergy.paper.code_fingerprint`): the key of its
    chunks. ``config`` is anything :func:`jaxenergy.results.dumps_json` writes."""
    blob = json.dumps({"study": study, "config": json.loads(dumps_json(config)), "version": __version__,
                       "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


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


# Layout of a chunk file (bump when it changes: older files are recomputed).
CHUNK_SCHEMA = 1
_CHUNK_ENTRY = {"chunk_schema": "int", "key": "str", "index": "int", "sha256": "str"}


def _rows_hash(columns: list, rows: list) -> str:
    canonical = json.dumps({"columns": columns, "rows": rows}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


class ChunkStore:
    """Numbered chunks of a study's rows, one JSON file each in ``folder`` (``chunk_00000.json`` ...).

    A chunk file is ``{"chunk_schema", "key", "index", "columns", "sha256", "rows"}``: the rows
    (lists of strings under ``columns``), the configuration key they were computed under
    (:func:`config_key`) and the SHA-256 of their canonical JSON. A rerun uses a chunk only if it
    is UTF-8 JSON of that layout, its key is this run's, its index and columns are the ones
    looked up, it has the expected number of rows of strings and its hash matches them; any other
    file (another configuration, truncated, edited, another chunk's) is logged (logger
    ``jaxenergy.study``) and recomputed, and :attr:`rejected` names it. ``folder`` is created;
    ``key``: :func:`config_key`.
    """

    def __init__(self, folder, columns: list, key: str):
        self.folder = str(folder)
        self.columns = list(columns)
        self.key = key
        self.rejected: list = []
        os.makedirs(self.folder, exist_ok=True)

    def path(self, index: int) -> str:
        return os.path.join(self.folder, f"chunk_{index:05d}.json")

    def problem(self, index: int, rows: int) -> str:
        """"" if chunk ``index`` is on disk, valid, with ``rows`` rows; else why not ("absent")."""
        entry, reason = read_json_file(self.path(index))
        if entry is None:
            return reason or "absent"
        problems = schema_problems(entry, _CHUNK_ENTRY)
        if problems:
            return "not a chunk file: " + "; ".join(problems[:3])
        if entry["chunk_schema"] != CHUNK_SCHEMA:
            return f"chunk layout {entry['chunk_schema']} (expected {CHUNK_SCHEMA})"
        if entry["key"] != self.key:
            return f"key {entry['key']!r}: written under another configuration or code (this run's is {self.key!r})"
        if entry["index"] != index:
            return f"index {entry['index']}: expected {index} (another chunk's file)"
        if entry.get("columns") != self.columns:
            return "columns differ from this study's"
        got = entry.get("rows")
        if not (isinstance(got, list) and all(isinstance(r, list) and len(r) == len(self.columns)
                                               and all(isinstance(v, str) for v in r) for r in got)):
            return f"rows: expected lists of {len(self.columns)} strings"
        if len(got) != rows:
            return f"{len(got)} rows: expected {rows}"
        if _rows_hash(self.columns, got) != entry["sha256"]:
            return "content hash mismatch (the rows were edited after they were written)"
        return ""

    def done(self, index: int, rows: int) -> bool:
        """Chunk ``index`` is on disk and valid with ``rows`` rows (else it is redone; the
        reason of a rejected file is logged)."""
        reason = self.problem(index, rows)
        if reason and reason != "absent":
            log.warning("chunk %s: %s; recomputing it", self.path(index), reason)
            self.rejected.append({"file": os.path.basename(self.path(index)), "reason": reason})
        return not reason

    def save(self, index: int, rows: list) -> None:
        """Rows (dicts keyed by :attr:`columns`, values written as strings) as chunk ``index``."""
        table = [[str(r[c]) for c in self.columns] for r in rows]
        atomic_write(self.path(index), dumps_json({"chunk_schema": CHUNK_SCHEMA, "key": self.key, "index": index,
                                                   "columns": self.columns, "sha256": _rows_hash(self.columns, table),
                                                   "rows": table}))

    def rows(self, sizes: list) -> list:
        """The rows (dicts) of chunks 0 .. len(sizes)-1 in order, chunk k with ``sizes[k]`` rows;
        every one must be valid."""
        out = []
        for i, n in enumerate(sizes):
            reason = self.problem(i, n)
            if reason:
                raise JaxEnergyError(f"chunk {i} of {len(sizes)} in {self.folder}: {reason}: expected every chunk "
                                     "done (rerun the study to finish it)")
            entry, _ = read_json_file(self.path(i))
            out += [dict(zip(self.columns, r)) for r in entry["rows"]]
        return out


def kept_throughput(out_dir, key: str, computed: int, tput: dict) -> dict:
    """The throughput line of a summary: this run's, or, when it computed nothing, that of the
    run that did the work if ``out_dir/summary.json`` was written under the same ``key``."""
    old, _ = read_json_file(os.path.join(out_dir, "summary.json"))
    if computed == 0 and isinstance(old, dict) and old.get("config_key") == key and "throughput" in old:
        return old["throughput"]
    return tput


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

# The columns of a sweep's row: the unconstrained optimum (the paper's problem) and, beside it,
# the headline: the optimum with the rated limits enforced (LimitOptions(enforce=True)), its
# status per point ("feasible", "limits": no finalist within the limits, or why the task has
# none), and whether each optimum lies on a corner of the box of the free angles.
RESULT_COLUMNS = ["family", "nominal_J", "optimal_J", "saving_percent", "feasible", "nominal_feasible",
                  "peak_joint_speed", "min_manipulability", "winner", "params", "status", "reason",
                  "enforced_J", "enforced_saving_percent", "enforced_feasible", "enforced_status", "enforced_params",
                  "corner", "enforced_corner"]


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if v is None:
        return "nan"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}"
    return str(v)


# A parameter within this share of its angle's range from a bound lies on the bound.
CORNER_RTOL = 1e-6


def on_corner(task, family: str, params) -> bool:
    """Every parameter of the profile at a bound of its angle (a corner of the box of the free
    angles, within :data:`CORNER_RTOL` of the range): the bounds, not the energy, stopped it."""
    from jaxenergy.profiles import get_profile

    x = np.asarray(params, dtype=float).reshape(-1)
    k = get_profile(family).n_params
    lo = np.repeat([task.lower[i] for i in task.free_index], k)
    up = np.repeat([task.upper[i] for i in task.free_index], k)
    if x.size == 0 or x.size != lo.size or not np.all(np.isfinite(x)):
        return False
    tol = CORNER_RTOL * (up - lo)
    return bool(np.all((np.abs(x - lo) <= tol) | (np.abs(x - up) <= tol)))


def enforced_optima(tasks, family: str, opt, batch: int, robot=None) -> list:
    """The energy optimum of ``family`` on every task with the rated limits enforced
    (:func:`jaxenergy.optimizer.optimize_many`, ``LimitOptions(enforce=True)``, in lockstep,
    ``batch`` tasks' starts per compiled call; a task without an optimum gets its status;
    ``robot`` None: :func:`jaxenergy.robot.default_robot`)."""
    import dataclasses

    from jaxenergy.limits import LimitOptions
    from jaxenergy.optimizer import optimize_many

    run = dataclasses.replace(opt, chunk=max(opt.chunk, batch * opt.n_starts))
    return optimize_many([(t, family, "energy") for t in tasks], robot, opt=run, limits=LimitOptions(enforce=True),
                         on_failure="status")


def result_row(result, j: int, enforced=None, task=None) -> dict:
    """Task ``j`` of a :class:`jaxenergy.sweep.SweepResult` as strings under :data:`RESULT_COLUMNS`
    (``feasible`` columns empty for a skipped task; ``params`` joined by ``;``): the figures of
    its record (:func:`jaxenergy.results.figures_to_json`), and with ``enforced`` (its
    :func:`enforced_optima` result) and ``task`` the headline columns."""
    from jaxenergy.results import figures_to_json

    ok = result.status[j] == "ok"
    r = result.results[j] if result.results else None
    fig = figures_to_json(r.figures) if r is not None and r.figures is not None else {
        "energy_J": result.energy[j], "peak_joint_speed_rad_s": result.peak_joint_speed[j],
        "min_manipulability": result.min_manipulability[j]}
    energy = result.energy[j] if ok else fig["energy_J"]
    row = {"family": result.kind, "nominal_J": _fmt(result.nominal_energy[j]), "optimal_J": _fmt(energy),
           "saving_percent": _fmt(result.saving_percent[j]),
           "feasible": _fmt(result.feasible[j]) if ok else "", "nominal_feasible": _fmt(result.nominal_feasible[j]),
           "peak_joint_speed": _fmt(fig["peak_joint_speed_rad_s"]), "min_manipulability": _fmt(fig["min_manipulability"]),
           "winner": str(result.winner[j]), "params": ";".join(f"{x:.10g}" for x in result.params[j]),
           "status": str(result.status[j]), "reason": str(result.reason[j])}
    row.update(dict.fromkeys(RESULT_COLUMNS[12:], ""))
    if task is not None and ok:
        row["corner"] = _fmt(on_corner(task, result.kind, result.params[j]))
    if enforced is not None:
        e, nominal = enforced, float(result.nominal_energy[j])
        row["enforced_status"] = optimum_status(e)
        if e.status == "ok":
            with np.errstate(invalid="ignore", divide="ignore"):
                row.update(enforced_J=_fmt(e.energy), enforced_saving_percent=_fmt(100.0 * (1.0 - e.energy / nominal)),
                           enforced_feasible=_fmt(bool(e.feasible)),
                           enforced_params=";".join(f"{x:.10g}" for x in e.params))
            if task is not None:
                row["enforced_corner"] = _fmt(on_corner(task, result.kind, e.params))
    return row


def headline(rows) -> dict:
    """Per family: the points, the optima within the rated limits, the saving of the optimum
    with the limits enforced over its feasible points (the headline) and of the unconstrained
    optimum over every optimised point (beside it), and the optima on a corner of the angle box."""
    out = {}
    for fam in dict.fromkeys(r["family"] for r in rows if r.get("family")):
        mine = [r for r in rows if r.get("family") == fam and r["status"] == "ok"]

        def stats(values):
            v = np.array([float(x) for x in values if x not in ("", "nan")])
            return {} if not v.size else {"mean": float(v.mean()), "median": float(np.median(v)),
                                          "min": float(v.min()), "max": float(v.max()), "points": int(v.size)}

        feasible = [r for r in mine if r.get("enforced_status") == "feasible"]
        out[fam] = {"points": len(mine),
                    "enforced_feasible": len(feasible),
                    "enforced_infeasible": sum(r.get("enforced_status") not in ("feasible", "") for r in mine),
                    "unconstrained_feasible": sum(r["feasible"] == "True" for r in mine),
                    "saving_percent_enforced_feasible": stats(r["enforced_saving_percent"] for r in feasible),
                    "saving_percent_unconstrained": stats(r["saving_percent"] for r in mine),
                    "corner_unconstrained": sum(r.get("corner") == "True" for r in mine),
                    "corner_enforced": sum(r.get("enforced_corner") == "True" for r in mine)}
    return out


def optimum_status(result) -> str:
    """The status of an optimum in a study's headline: ``"feasible"`` (within the rated limits),
    ``"limits"`` (not), or why the task has none (its ``status``)."""
    if getattr(result, "status", "ok") != "ok":
        return str(result.status)
    return "feasible" if result.feasible else "limits"


def optimum_summary(task, family: str, result, nominal_J: float) -> dict:
    """One optimum (an :class:`jaxenergy.optimizer.OptimizeResult`) as a point of a study's headline:
    ``energy_J``, ``saving_percent`` against ``nominal_J``, ``status`` (``"feasible"``: within the
    rated limits, ``"limits"``: not, or why the task has none), ``reason``, ``params`` and
    ``corner`` (:func:`on_corner`)."""
    good = getattr(result, "status", "ok") == "ok"
    energy = float(result.energy)
    with np.errstate(invalid="ignore", divide="ignore"):
        saving = 100.0 * (1.0 - energy / float(nominal_J))
    return {"energy_J": energy, "saving_percent": float(saving) if good else float("nan"),
            "status": optimum_status(result),
            "feasible": bool(good and result.feasible), "reason": str(result.infeasible_reason),
            "params": [float(x) for x in np.asarray(result.params).reshape(-1)],
            "corner": bool(good and on_corner(task, family, result.params))}


def optimum_point(task, family: str, nominal_J: float, unconstrained, enforced) -> dict:
    """A study's headline at one point: the optimum of ``family`` with the rated limits enforced
    (``enforced``, the headline) and the unconstrained one beside it (:func:`optimum_summary`)."""
    return {"family": family, "nominal_J": float(nominal_J),
            "enforced": optimum_summary(task, family, enforced, nominal_J),
            "unconstrained": optimum_summary(task, family, unconstrained, nominal_J)}


HEADLINE_TEXT = ("Headline: the saving of the optimum with the rated limits enforced (joint position, speed, peak "
                 "and RMS torque: `LimitOptions(enforce=True)`); beside it the unconstrained optimum (the paper's "
                 "problem).")


def _corner_note(family: str, corners: int, points: int) -> str:
    return (f"- {family}: {corners} of {points} unconstrained optima lie on a corner of the angle box: there the "
            "saving is capped by the bounds, not by the energy.")


def points_markdown(title: str, points: list) -> str:
    """results.md of a study of a few points: one table row per ``(label, point)`` (``point`` an
    :func:`optimum_point`, or ``{"family", "unreachable": why}``), then the corner notes."""
    lines = [f"# {title}", "", HEADLINE_TEXT + " Status `feasible`: within the limits; `limits`: no finalist "
             "within them. `*`: the optimum lies on a corner of the angle box.", "",
             "| point | family | nominal E [J] | enforced E [J] | enforced saving [%] | enforced status | "
             "unconstrained E [J] | unconstrained saving [%] | unconstrained within limits |",
             "|---|---|---|---|---|---|---|---|---|"]
    corners: dict = {}
    for label, pt in points:
        fam = pt["family"]
        if "unreachable" in pt:
            lines.append(f"| {label} | {fam} | out of reach | - | - | - | - | - | - |")
            continue
        e, u = pt["enforced"], pt["unconstrained"]
        n, c = corners.get(fam, (0, 0))
        corners[fam] = (n + 1, c + u["corner"])
        star = lambda x: " *" if x["corner"] else ""  # noqa: E731
        lines.append(f"| {label} | {fam} | {pt['nominal_J']:.2f} | {e['energy_J']:.2f}{star(e)} | "
                     f"{e['saving_percent']:.2f} | {e['status']} | {u['energy_J']:.2f}{star(u)} | "
                     f"{u['saving_percent']:.2f} | {'yes' if u['feasible'] else 'no'} |")
    notes = [_corner_note(f, c, n) for f, (n, c) in corners.items() if c]
    return "\n".join(lines + ([""] + notes if notes else [])) + "\n"


def headline_markdown(title: str, head: dict) -> str:
    """results.md of a sweep: the headline per family (module docstring of each study)."""
    lines = [f"# {title}", "",
             "Headline: the saving of the optimum with the rated limits enforced (joint position, speed, peak and "
             "RMS torque: `LimitOptions(enforce=True)`), over the points where it is feasible; beside it the "
             "unconstrained optimum (the paper's problem), over every optimised point. Per point: the CSV's "
             "`enforced_status` (feasible, limits: no finalist within the limits) and `corner`.", "",
             "| family | points | enforced: feasible | enforced saving [%] mean (min, max) | unconstrained: within "
             "limits | unconstrained saving [%] mean (min, max) | unconstrained optima on a corner |",
             "|---|---|---|---|---|---|---|"]

    def cell(st):
        return "-" if not st else f"{st['mean']:.2f} ({st['min']:.2f}, {st['max']:.2f})"

    for fam, h in head.items():
        lines.append(f"| {fam} | {h['points']} | {h['enforced_feasible']} of {h['points']} | "
                     f"{cell(h['saving_percent_enforced_feasible'])} | {h['unconstrained_feasible']} of {h['points']} | "
                     f"{cell(h['saving_percent_unconstrained'])} | {h['corner_unconstrained']} of {h['points']} |")
    notes = [_corner_note(fam, h["corner_unconstrained"], h["points"]) for fam, h in head.items()
             if h["corner_unconstrained"]]
    if notes:
        lines += [""] + notes
    return "\n".join(lines) + "\n"


def sweep_variants(out_dir, columns: list, cases, families, values, make_task, describe, opt, batch: int,
                   desc: str, key: str, robot=None):
    """Optimise every (test case, family) over task variants: the loop of the one-quantity sweeps.

    Part ``k`` of ``[(case, family) for case in cases for family in families]`` is one
    :class:`ChunkStore` chunk in ``out_dir/chunks``: the tasks ``make_task(task, v)`` for every
    ``v`` of ``values``, optimised at once by :func:`jaxenergy.sweep.optimize_tasks` (``opt``,
    ``batch`` tasks per compiled call, on ``robot``) and with the limits enforced
    (:func:`enforced_optima`), saved as rows ``{"task": case, **describe(v, variant),
    **result_row(...)}``; a valid chunk of configuration ``key`` is skipped. Returns (all rows
    in order, tasks computed in this run, wall seconds).
    """
    import time

    from jaxenergy.sweep import optimize_tasks
    from jaxenergy.taskfile import resolve_task

    store = ChunkStore(os.path.join(out_dir, "chunks"), columns, key)
    parts = [(c, f) for c in cases for f in families]
    values = list(values)
    t0 = time.perf_counter()
    bar = progress_bar(len(parts) * len(values), desc, "task")
    computed = 0
    for k, (case, family) in enumerate(parts):
        if not store.done(k, len(values)):
            tasks = [make_task(resolve_task(case), v) for v in values]
            res = optimize_tasks(tasks, family, robot=robot, opt=opt, chunk=batch)
            enforced = enforced_optima(tasks, family, opt, batch, robot=robot)
            store.save(k, [dict(task=case, **describe(v, t), **result_row(res, j, enforced[j], t))
                           for j, (v, t) in enumerate(zip(values, tasks))])
            computed += len(tasks)
        bar.update(len(values))
    bar.close()
    return store.rows([len(values)] * len(parts)), computed, time.perf_counter() - t0


def _floats(pts, key):
    return np.array([float(p[1][key]) if p[1].get(key, "") not in ("",) else np.nan for p in pts])


def write_variant_sweep(out, name: str, rows, columns, x_key: str, xlabel: str, title: str, label: str) -> dict:
    """The files of a sweep over one task variant (bounds, duration): ``<name>.csv``, its plot
    ``<name>.png`` (:func:`plot_saving`) and ``results.md`` (``"<label>: <title>"``); returns the
    headline (:func:`headline`)."""
    write_csv(os.path.join(out, f"{name}.csv"), rows, columns)
    plot_saving(rows, x_key, xlabel, os.path.join(out, f"{name}.png"), title)
    head = headline(rows)
    atomic_write(os.path.join(out, "results.md"), headline_markdown(f"{label}: {title[0].lower()}{title[1:]}", head))
    return head


def plot_saving(rows, x_key: str, xlabel: str, path, title: str, group_key: str = "task") -> None:
    """Saving [%] (top) and energies [J] (bottom) against ``x_key``, one column per ``group_key`` value
    and one colour per family: the optimum with the rated limits enforced (solid; a filled marker:
    within the limits, hollow: no finalist within them) and the unconstrained one (dashed)."""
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
            sav, opt = _floats(pts, "saving_percent"), _floats(pts, "optimal_J")
            sav_e, opt_e = _floats(pts, "enforced_saving_percent"), _floats(pts, "enforced_J")
            feas = np.array([p[1].get("enforced_status") == "feasible" for p in pts])
            line, = axes[0, c].plot(x, sav_e, "-", label=f"{fam}, limits enforced")
            col = line.get_color()
            axes[0, c].plot(x[feas], sav_e[feas], "o", color=col)
            axes[0, c].plot(x[~feas], sav_e[~feas], "o", mfc="none", color=col)
            axes[0, c].plot(x, sav, "--", color=col, lw=0.9, label=f"{fam}, unconstrained")
            axes[1, c].plot(x, opt_e, "-", color=col, label=f"{fam} optimum, limits enforced")
            axes[1, c].plot(x, opt, "--", color=col, lw=0.9, label=f"{fam} optimum, unconstrained")
            if k == 0:
                axes[1, c].plot(x, _floats(pts, "nominal_J"), "k:", label="nominal")
        axes[0, c].set_title(str(g), fontsize=10)
        axes[1, c].set_xlabel(xlabel)
        for ax, ylabel in zip(axes[:, c], ("saving [%]", "energy [J]")):
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(title + " (solid: limits enforced, hollow marker: no optimum within the limits; dashed: "
                 "unconstrained)", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)


__all__ = ["optimum_summary", "optimum_point", "points_markdown", "add_tool_argument", "tool_robot", "tool_record", "on_corner", "enforced_optima", "headline", "headline_markdown", "CORNER_RTOL", "run", "StudyParser", "positive_int", "check_family", "check_task", "check_robots", "command_line",
           "config_key", "kept_throughput", "CHUNK_SCHEMA", "quick_optimizer", "QUICK_BATCH", "write_csv", "read_csv", "ChunkStore", "progress_bar", "save_figure", "RESULT_COLUMNS", "result_row",
           "plot_saving"]
