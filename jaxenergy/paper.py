"""The paper's study: the 20 optimisations of Tables 5-8 beside the published numbers.

:func:`reproduce` writes ``results.json``, ``results.md``, the figures 2-6 and a validated,
resumable row cache (``rows/``, :func:`load_cached_row`) into its output folder (docs/internals.md).
Files are written atomically; progress goes to an optional reporter; this module prints nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import time

import numpy as np

from jaxenergy import profiles as prof
from jaxenergy.electrical import EnergyOptions
from jaxenergy.figures import FORMATS, BackgroundFigures
from jaxenergy.optimizer import OptimizerOptions, compile_stats, evaluator, optimize_many
from jaxenergy.errors import JaxEnergyError
from jaxenergy.limits import add_payload_check
from jaxenergy.results import (CLAIMS, SCHEMA_VERSION, atomic_write, claims_of, describe, dumps_json, parse_row,
                               physical_text, schema_problems, write_json)
from jaxenergy.robot import Robot, ur5
from jaxenergy.tool import NO_TOOL, Tool, is_zero, tool_to_dict, with_tool
from jaxenergy.taskfile import check_profile_params, load_builtin, param_names
from jaxenergy.verify import SUMMARY_KEYS, compare_claim, prepare_verification, verify_rows

log = logging.getLogger(__name__)

# Bump when the optimiser or the model changes results (invalidates the row cache).
CODE_VERSION = "optimize-2"

TEST_CASES = ("paper-tc1", "paper-tc2")
OBJECTIVE_NAMES = ("energy", "manipulability")
PROFILE_ROWS = ("constant", "linear", "trapezoidal", "poly3", "poly5")
ROW_LABELS = {
    "none": "No optimization",
    "constant": "Constant pitch and yaw",
    "linear": "Constant speed pitch and yaw",
    "trapezoidal": "Trapezoidal pitch and yaw speed profile",
    "poly3": "Poly3 pitch and yaw",
    "poly5": "Poly5 pitch and yaw",
}
TABLE_NUMBER = {("paper-tc1", "energy"): 5, ("paper-tc1", "manipulability"): 6,
                ("paper-tc2", "energy"): 7, ("paper-tc2", "manipulability"): 8}

# Published numbers (Boscariol & Richiedei 2020, Section 4, Tables 5-8):
# energy [J], energy saving [%] (negative = more energy), manipulability index [s],
# manipulability change [%] (the "Delta" column of Tables 6 and 8).
PAPER = {
    ("paper-tc1", "energy"): {
        "none": (220.4, None, 0.0476, None),
        "constant": (214.5, 2.68, 0.0507, None),
        "linear": (185.2, 15.97, 0.0499, None),
        "trapezoidal": (179.4, 18.60, 0.0499, None),
        "poly3": (181.1, 17.83, 0.0488, None),
        "poly5": (179.9, 18.37, 0.0502, None),
    },
    ("paper-tc1", "manipulability"): {
        "none": (220.4, None, 0.0476, None),
        "constant": (238.4, -8.17, 0.0508, 6.72),
        "linear": (227.9, -3.4, 0.0563, 18.27),
        "trapezoidal": (226.5, -2.77, 0.0570, 19.75),
        "poly3": (226.9, -2.95, 0.0572, 20.12),
        "poly5": (227.7, -3.31, 0.0575, 20.81),
    },
    ("paper-tc2", "energy"): {
        "none": (222.7, None, 0.0654, None),
        "constant": (218.9, 1.71, 0.0305, None),
        "linear": (205.2, 7.86, 0.0658, None),
        "trapezoidal": (202.8, 8.94, 0.0656, None),
        "poly3": (211.6, 4.98, 0.0650, None),
        "poly5": (208.1, 6.56, 0.0653, None),
    },
    ("paper-tc2", "manipulability"): {
        "none": (222.7, None, 0.0654, None),
        "constant": (223.4, -0.31, 0.0870, 32.02),
        "linear": (229.0, -2.83, 0.0874, 33.64),
        "trapezoidal": (228.9, -2.78, 0.0874, 33.64),
        "poly3": (228.7, -2.69, 0.0874, 33.64),
        "poly5": (228.7, -2.69, 0.0874, 33.64),
    },
}


# Printed numbers that disagree with the paper's own other columns (transcription checked
# against the paper text): Table 8, constant row: (0.0870 - 0.0654) / 0.0654 = 33.03 %, printed 32.02 %.
PAPER_INCONSISTENCIES = {("paper-tc2", "manipulability", "constant", "manipulability_change_percent"): 33.03}


def paper_numbers(case: str, objective: str, profile: str) -> dict:
    """The published figures of one table row (None where the paper prints "-")."""
    e, s, m, dm = PAPER[(case, objective)][profile]
    return {"energy_J": e, "saving_percent": s, "manipulability_index": m, "manipulability_change_percent": dm}


# ---------------------------------------------------------------------------------------
# Row cache.


# Modules whose source does not shape a row (the command line, the figures, ``python -m``).
# Every other module does: the model, the optimiser, the limits, this study, the rows'
# verification (simulate, verify, mjcf) and the files written (results).
_NOT_IN_FINGERPRINT = {"cli.py", "figures.py", "__main__.py"}


def code_fingerprint() -> str:
    """Hash of the source of every module that shapes a row (all of ``jaxenergy/*.py`` but
    the command line, the figures and ``__main__``): a change of the model, the optimiser,
    the study or the verification invalidates the row cache."""
    folder = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256(CODE_VERSION.encode())
    for name in sorted(os.listdir(folder)):
        if name.endswith(".py") and name not in _NOT_IN_FINGERPRINT:
            with open(os.path.join(folder, name), "rb") as f:
                h.update(name.encode() + b"\0" + f.read())
    return h.hexdigest()[:16]


def row_key(task, profile: str, objective: str, opt: OptimizerOptions, options: EnergyOptions,
            tool: Tool = NO_TOOL) -> str:
    """Hash of everything a row's result depends on (task, profile, objective, options, tool, code)."""
    spec = {"task": task.to_dict(), "profile": profile, "objective": objective, "optimizer": opt.to_dict(),
            "energy": repr(options), "code": code_fingerprint(), "families": list(prof.family_names())}
    if not is_zero(tool):
        spec["tool"] = tool_to_dict(tool)
    blob = json.dumps(spec, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


# Layout of a row-cache file (bump when it changes: older files are recomputed).
CACHE_SCHEMA = 2
_ENTRY_SCHEMA = {"cache_schema": "int", "key": "str", "code_fingerprint": "str", "sha256": "str", "row": "object"}

# Every key and value kind of a study row (what results.json, results.md, the findings and
# the verification read of it); jaxenergy.results.KINDS names the kinds.
ROW_SCHEMA = {
    "test_case": "str", "task": "str", "task_spec": "object", "objective": "str", "profile": "str",
    "label": "str", "table": "int", "params": "numbers",
    "energy_J": "finite", "saving_percent": "finite", "manipulability_index": "finite",
    "manipulability_change_percent": "finite", "inverse_manipulability_s": "number",
    "min_manipulability": "number", "peak_joint_speed_rad_s": "number", "peak_motor_torque_Nm": "number",
    "paper": "object", "optimizer": "object", "limits": "object?", "within_limits": "bool?", "limits_note": "str",
}
# The keys that name what a row is (equal to what this study would write for it).
_IDENTITY = ("test_case", "task", "task_spec", "objective", "profile", "label", "table", "paper")


def content_hash(row: dict) -> str:
    """SHA-256 of the canonical JSON of a row (sorted keys, the package's number encoding)."""
    canonical = json.dumps(json.loads(dumps_json(row)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def cache_entry(key: str, row: dict) -> dict:
    """The content of a row-cache file (module docstring)."""
    row = json.loads(dumps_json(row))
    return {"cache_schema": CACHE_SCHEMA, "key": key, "code_fingerprint": code_fingerprint(),
            "sha256": content_hash(row), "row": row}


def read_json_file(path: str):
    """(content, "") of a JSON file; (None, "") when absent; (None, reason) when unreadable."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except FileNotFoundError:
        return None, ""
    except OSError as e:
        return None, f"unreadable ({e.strerror or e})"
    try:
        return json.loads(raw.decode("utf-8")), ""
    except UnicodeDecodeError:
        return None, "not UTF-8 text"
    except json.JSONDecodeError as e:
        return None, f"not valid JSON ({e.msg} at line {e.lineno} column {e.colno}: truncated or edited)"
    except (ValueError, RecursionError) as e:
        return None, f"not valid JSON ({type(e).__name__}: {str(e)[:60]})"


def load_cached_row(path: str, key: str, case: str, objective: str, profile: str):
    """A cached study row if its entry is valid (module docstring), with the reason if not.

    The figures are not checked here (:func:`cached_row_figures_problem`, after the batch
    re-evaluation).

    Returns:
      ``(row, "")`` for a valid entry, ``(None, "")`` when there is none, ``(None, reason)``
      for an entry that must be recomputed (reason: one phrase).
    """
    entry, reason = read_json_file(path)
    if entry is None:
        return None, reason
    problems = schema_problems(entry, _ENTRY_SCHEMA)
    if problems:
        return None, "not a row-cache entry: " + "; ".join(problems[:3])
    if entry["cache_schema"] != CACHE_SCHEMA:
        return None, f"cache layout {entry['cache_schema']} (expected {CACHE_SCHEMA})"
    if entry["key"] != key:
        return None, f"key {entry['key']!r}: expected {key!r} (an entry of another row)"
    fp = code_fingerprint()
    if entry["code_fingerprint"] != fp:
        return None, f"stale: written by code {entry['code_fingerprint']!r}, this code is {fp!r}"
    row = entry["row"]
    if content_hash(row) != entry["sha256"]:
        return None, "content hash mismatch (the row was edited after it was written)"
    problems = schema_problems(row, ROW_SCHEMA)
    if problems:
        return None, "row " + "; ".join(problems[:3])
    task = load_builtin(case)
    expected = {"test_case": case, "task": case, "objective": objective, "profile": profile,
                "label": ROW_LABELS[profile], "table": TABLE_NUMBER[(case, objective)],
                "paper": paper_numbers(case, objective, profile), "task_spec": task.to_dict()}
    for k in _IDENTITY:
        if row[k] != expected[k]:
            return None, f"{k} = {describe(row[k])}: expected {describe(expected[k])} (an entry of another row)"
    try:
        parsed = parse_row(row)  # the task spec and the parameters' count
        check_profile_params(task, profile, row["params"])  # an optimum lies within the bounds
    except JaxEnergyError as e:
        return None, str(e)
    if parsed.task != task:
        return None, "task_spec is not the test case's task"
    return row, ""


def cached_row_figures_problem(row: dict, recomputed: dict) -> str:
    """"" if every figure of a cached row agrees with ``recomputed`` (the row :func:`_row_dict`
    builds from an exact re-evaluation of its parameters), else the disagreements."""
    bad = []
    for k in CLAIMS:
        if k in recomputed:
            c = compare_claim(k, row.get(k), recomputed[k])
            if not c["ok"]:
                bad.append(f"{k}: {c['reason']}")
    return "" if not bad else "figures disagree with the exact re-evaluation of its parameters: " + "; ".join(bad)


# ---------------------------------------------------------------------------------------
# The study.


# A row whose motion is singular or non-physical (jaxenergy.limits.physical_summary) has no
# energy and no saving (None; "infeasible" in results.md); a saving needs a physical baseline.
_NOMINAL_INFEASIBLE = "a singular or non-physical motion (`jaxenergy evaluate` names the time, joint and value)"


def _physical(rec, opt_result=None) -> tuple[bool, str]:
    """(physical, note) of a row's motion (its record, :class:`jaxenergy.record.Figures`): the
    optimiser's report, else the record's own (reachable, finite, not singular)."""
    if opt_result is not None and opt_result.limits is not None:
        ok = bool(opt_result.limits["physical"]["ok"])
        note = physical_text(opt_result.limits)
    else:
        ok, note = bool(rec.admissible), ""
    ok = ok and math.isfinite(float(rec.energy))
    return ok, "" if ok else (note or _NOMINAL_INFEASIBLE)


def _row_dict(case, objective, profile, params, rec, base, opt_result=None):
    """A row of the study: the record ``rec`` of its motion and ``base`` of the nominal (scalar
    :class:`jaxenergy.record.Figures`), its figures :func:`jaxenergy.results.claims_of` them."""
    physical, note = _physical(rec, opt_result)
    claims = claims_of(rec, base.energy, base.manipulability_index, physical, _physical(base)[0])
    row = {
        "test_case": case, "task": case, "task_spec": load_builtin(case).to_dict(),
        "objective": objective, "profile": profile, "label": ROW_LABELS[profile],
        "table": TABLE_NUMBER[(case, objective)],
        "params": [float(x) for x in params],
        **{k: v for k, v in claims.items() if not k.startswith("baseline_")},  # the baseline is a row
        "physical": physical,
        "physical_note": note,
        "paper": paper_numbers(case, objective, profile),
    }
    if opt_result is not None:
        r = opt_result
        row["optimizer"] = {
            "winner": r.winner, "winner_converged": r.winner_converged,
            "converged": r.converged.tolist(), "ok": r.ok.tolist(), "evaluations": r.evaluations,
            "stages": {k: v._asdict() for k, v in r.stages.items()},
            "finalists": r.history["finalists"].tolist(),
        }
        row["limits"] = r.limits
        row["within_limits"] = r.feasible
        row["limits_note"] = r.infeasible_reason
    return row


def row_count(cases=TEST_CASES, objectives=OBJECTIVE_NAMES, profiles=PROFILE_ROWS) -> int:
    """Rows :func:`reproduce` reports progress for: one baseline per case, then the optimisations."""
    return len(cases) * (1 + len(objectives) * len(profiles))


def reproduce(out: str = "results", cases=TEST_CASES, objectives=OBJECTIVE_NAMES, profiles=PROFILE_ROWS,
              opt: OptimizerOptions = OptimizerOptions(), options: EnergyOptions = EnergyOptions(),
              figures: bool = True, figure_cases=("paper-tc1",), progress=None,
              verify: str | None = None, figure_format: str = "png", tool: Tool = NO_TOOL) -> dict:
    """Run the study into folder ``out`` (resumable); returns the results.json content.

    Args:
      out: output folder (created); ``out/rows`` holds the per-row cache (the rows still to
        optimise, of every case, are one lockstep run of
        :func:`jaxenergy.optimizer.optimize_many`, written when it ends).
      cases, objectives, profiles: subsets of the study (default: all 20 optimisations).
      opt, options: optimiser and energy-model settings (part of each row's cache key).
      figures: also write the figures (matplotlib, Agg) of the cases in ``figure_cases``
        (default test case 1, as in the paper; test case 2 adds ``*_tc2.png``), drawn in a
        background thread while the rows are verified
        (:class:`jaxenergy.figures.BackgroundFigures`).
      figure_format: their file format, one of :data:`jaxenergy.figures.FORMATS` (``"png"``,
        the default; ``"svg"`` or ``"pdf"``: vector), checked before any work.
      progress: None, or a reporter of the study's progress for :func:`row_count` rows, with
        ``stage(label)`` (a new stage begins), ``progress(stage, done, total)`` (the
        optimiser's callback, :func:`jaxenergy.optimizer.optimize_many`), ``row_done(n, text)``
        (n more rows finished) and ``finish(text)`` (the run ended); e.g.
        :class:`jaxenergy.cli.Progress`.
      verify: ``"mujoco"`` or ``"mjx"``: every row re-simulated by
        :func:`jaxenergy.verify.verify_rows` on that backend, its figures and pass/fail in the
        row's ``verified``; None: no verification.
      tool: the tool the UR5 carries (:class:`jaxenergy.tool.Tool`; default the bare flange,
        the paper's), part of each row's cache key and recorded in every row (``tool``).
    """
    if figure_format not in FORMATS:
        raise JaxEnergyError(f"figure format {figure_format!r}: expected one of {', '.join(FORMATS)}")
    t_start = time.perf_counter()
    robot = with_tool(ur5(), tool)
    rows_dir = os.path.join(out, "rows")
    os.makedirs(rows_dir, exist_ok=True)
    bar = progress
    if verify:  # the verification's plan program compiles in the background while the rows are optimised
        for case in cases:
            task = load_builtin(case)
            prepare_verification(robot, task, tuple(sorted({"none", *profiles})),
                                 max([prof.n_params(task, p) for p in profiles] + [1]),
                                 1 + len(objectives) * len(profiles), options)
    rows = []
    series = {}
    timing = {"cases": {}}
    cache_report = {"reused": 0, "recomputed": []}
    cases_state = {}
    for case in cases:
        t_case = time.perf_counter()
        task = load_builtin(case)
        ev = evaluator(robot, task, options, opt)
        # the cache entries of the case's rows, validated (load_cached_row); their figures are
        # checked below against the exact re-evaluation of their parameters
        order = [(o, p) for o in objectives for p in profiles]
        keys, paths, cached, rejected = {}, {}, {}, []
        for objective, profile in order:
            keys[(objective, profile)] = key = row_key(task, profile, objective, opt, options, tool)
            paths[(objective, profile)] = path = os.path.join(rows_dir, f"{case}-{objective}-{profile}-{key}.json")
            row, reason = load_cached_row(path, key, case, objective, profile)
            if row is not None:
                cached[(objective, profile)] = row
            elif reason:
                rejected.append((path, reason))
        # one batch: the baseline (the "no optimisation" row of both tables) and every cached row
        if bar:
            bar.stage(f"{case} baseline" + (f" and the figures of {len(cached)} cached rows" if cached else "")
                      + " (compiling the kernel on first use)")
        family = [prof.family_index("constant")] + [prof.family_index(p) for _, p in cached]
        padded = [prof.pad_params(task, "constant", prof.nominal_params(task, "constant"))]
        padded += [prof.pad_params(task, p, row["params"]) for (_, p), row in cached.items()]
        fig = ev.exact(np.array(family), np.stack(padded)).numpy()
        base = fig.take(0)
        if bar:
            bar.row_done(1, f"{case} baseline: " + (f"{float(base.energy):.3f} J" if _physical(base)[0]
                                                   else "infeasible"))
        done = {}
        for k, ((objective, profile), row) in enumerate(cached.items(), start=1):
            expected = _row_dict(case, objective, profile, row["params"], fig.take(k), base)
            problem = cached_row_figures_problem(row, expected)
            if problem:
                rejected.append((paths[(objective, profile)], problem))
            else:
                done[(objective, profile)] = row
        for path, reason in rejected:
            log.warning("row cache %s: %s; recomputing the row", path, reason)
            cache_report["recomputed"].append({"file": os.path.basename(path), "reason": reason})
        cache_report["reused"] += len(done)
        if bar and done:
            bar.row_done(len(done), f"{case}: {len(done)} rows from the cache")
        cases_state[case] = {"task": task, "ev": ev, "base": base, "done": done,
                             "todo": [(o, p, paths[(o, p)], keys[(o, p)]) for o, p in order if (o, p) not in done]}
        timing["cases"][case] = time.perf_counter() - t_case
    # the rows still to optimise, of every case, in one lockstep run of the optimiser
    # (optimize_many: the same results as case by case; one screening, descent and final
    # stage for all of them)
    todo = [(case, *item) for case in cases for item in cases_state[case]["todo"]]
    if todo:
        t_opt = time.perf_counter()
        if bar:
            each = ", ".join(f"{case} {len(cases_state[case]['todo'])}" for case in cases if cases_state[case]["todo"])
            n_rejected = len(cache_report["recomputed"])
            bar.stage(f"optimising {len(todo)} rows ({each})"
                      + (f" ({n_rejected} cache entries rejected: corrupt, edited or stale)" if n_rejected else ""))
        results = optimize_many([(cases_state[case]["task"], profile, objective)
                                 for case, objective, profile, _, _ in todo], robot, options, opt, progress=bar)
        for (case, objective, profile, path, key), r in zip(todo, results):
            entry = cache_entry(key, _row_dict(case, objective, profile, r.params, r.figures,
                                               cases_state[case]["base"], r))
            write_json(path, entry)
            cases_state[case]["done"][(objective, profile)] = entry["row"]
        if bar:
            bar.row_done(len(todo), f"{len(todo)} rows optimised")
        timing["optimiser_s"] = time.perf_counter() - t_opt
    for case in cases:
        t_case = time.perf_counter()
        task, ev, base, done = (cases_state[case][k] for k in ("task", "ev", "base", "done"))
        for objective in objectives:
            rows.append(_row_dict(case, objective, "none", [], base, base))
            rows.extend(done[(objective, p)] for p in profiles)
        if figures and case in figure_cases and "energy" in objectives and "trapezoidal" in profiles:
            spath = os.path.join(rows_dir, f"{case}-series-{row_key(task, 'trapezoidal', 'energy', opt, options, tool)}.npz")
            data = None
            if os.path.exists(spath):
                try:
                    data = dict(np.load(spath))
                except (OSError, ValueError):
                    data = None
            if data is None:
                if bar:
                    bar.stage(f"{case}: time series for the figures")
                nominal = ev.series("constant", prof.nominal_params(task, "constant"))
                optimal = ev.series("trapezoidal", done[("energy", "trapezoidal")]["params"])
                data = {f"nominal_{k}": v for k, v in nominal.items()} | {f"optimal_{k}": v for k, v in optimal.items()}
                buf = io.BytesIO()
                np.savez(buf, **data)
                atomic_write(spath, buf.getvalue(), mode="wb")
            series[case] = data
        timing["cases"][case] += time.perf_counter() - t_case
    timing["optimise_s"] = time.perf_counter() - t_start
    # the figures, drawn in a background thread while the rows are verified (BackgroundFigures)
    drawing = None
    if figures and series:
        drawing = BackgroundFigures(out, figure_format)
        drawing.add(series)
    for r in rows if not is_zero(tool) else ():  # the robot the rows were planned with
        r["tool"] = tool_to_dict(tool)
        add_payload_check(r.get("limits"), robot, tool.payload)
    if verify:
        if bar:
            bar.stage(f"verifying {len(rows)} rows by simulation ({verify})")
        t0 = time.perf_counter()
        verify_study_rows(rows, robot, verify, options, progress=bar)
        timing["verify_s"] = time.perf_counter() - t0
    findings = assess(rows)
    result = {
        "schema_version": SCHEMA_VERSION,
        "study": "Boscariol & Richiedei (2020), Tables 5-8, reproduced with jaxenergy",
        "code_version": CODE_VERSION,
        "code_fingerprint": code_fingerprint(),
        "optimizer_options": opt.to_dict(),
        "energy_options": repr(options),
        "tasks": {c: load_builtin(c).to_dict() for c in cases},
        **({} if is_zero(tool) else {"tool": tool_to_dict(tool)}),
        "rows": rows,
        "findings": findings,
        "row_cache": cache_report,
        "compile": compile_stats(),
        "timing": timing,
    }
    if drawing is not None:
        if bar and not drawing.done():
            bar.stage("figures")
        result["figures"], timing["figures_s"] = drawing.result()
    timing["total_s"] = time.perf_counter() - t_start
    write_json(os.path.join(out, "results.json"), result)
    atomic_write(os.path.join(out, "results.md"), markdown(result))
    if bar:
        bar.finish(f"done: {os.path.join(out, 'results.json')}, results.md"
                   + (", figures" if figures and series else ""))
    return result


# ---------------------------------------------------------------------------------------
# Findings and the Markdown report.


# what a row keeps of its verification: the figures `jaxenergy verify` reports, and the failed checks
VERIFIED_KEYS = SUMMARY_KEYS + ("failed",)


def verify_study_rows(rows, robot: Robot, backend: str = "mujoco", options: EnergyOptions = EnergyOptions(),
                      progress=None) -> None:
    """Re-simulate the study's rows (:func:`jaxenergy.verify.verify_rows`, ``progress`` its
    callback); adds ``verified``.

    Rows that plan the same motion (a baseline appears under both objectives) are simulated
    once.
    """
    unique: dict = {}
    for r in rows:
        unique.setdefault((r["test_case"], r["profile"], tuple(r["params"])), r)
    reports = verify_rows(list(unique.values()), robot, backend=backend, options=options, progress=progress)
    by_key = dict(zip(unique, reports))
    for r in rows:
        rep = by_key[(r["test_case"], r["profile"], tuple(r["params"]))]
        r["verified"] = {"backend": backend, **{k: rep[k] for k in VERIFIED_KEYS if k in rep}}


def _verified_cell(r) -> str:
    v = r.get("verified")
    return "-" if v is None else ("yes" if v["ok"] else "**no** (" + ", ".join(v.get("failed", [])) + ")")


def _get(rows, case, objective, profile):
    return next((r for r in rows if (r["test_case"], r["objective"], r["profile"]) == (case, objective, profile)),
                None)


def assess(rows) -> list:
    """The paper's qualitative findings, each checked on our numbers and on the paper's."""
    out = []
    cases = sorted({r["test_case"] for r in rows})

    def add(claim, ours, paper, detail):
        out.append({"claim": claim, "ours": bool(ours), "paper": bool(paper), "reproduced": bool(ours) == bool(paper),
                    "detail": detail})

    def known(r):   # a row with an energy and a saving (a physical motion and baseline)
        return r.get("energy_J") is not None and r.get("saving_percent") is not None

    for case in cases:
        en, mn = ([r for r in rows if (r["test_case"], r["objective"]) == (case, objective)
                   and r["profile"] != "none" and known(r)] for objective in ("energy", "manipulability"))
        if en:
            add(f"{case}: every energy optimisation saves energy",
                all(r["saving_percent"] > 0 for r in en), all(r["paper"]["saving_percent"] > 0 for r in en),
                ", ".join(f"{r['profile']} {r['saving_percent']:.2f}% (paper {r['paper']['saving_percent']}%)" for r in en))
            ours_min = min(en, key=lambda r: r["saving_percent"])["profile"]
            paper_min = min(en, key=lambda r: r["paper"]["saving_percent"])["profile"]
            add(f"{case}: constant pitch and yaw is the least effective energy profile",
                ours_min == "constant", paper_min == "constant", f"least saving: ours {ours_min}, paper {paper_min}")
            ours_best = max(en, key=lambda r: r["saving_percent"])["profile"]
            paper_best = max(en, key=lambda r: r["paper"]["saving_percent"])["profile"]
            add(f"{case}: the trapezoidal profile saves the most energy",
                ours_best == "trapezoidal", paper_best == "trapezoidal", f"best: ours {ours_best}, paper {paper_best}")
        if mn:
            add(f"{case}: maximising manipulability does not reduce the energy (saving <= 0)",
                all(r["saving_percent"] <= 0 for r in mn), all(r["paper"]["saving_percent"] <= 0 for r in mn),
                ", ".join(f"{r['profile']} {r['saving_percent']:.2f}% (paper {r['paper']['saving_percent']}%)" for r in mn))
            add(f"{case}: maximising manipulability raises the manipulability index",
                all(r["manipulability_change_percent"] > 0 for r in mn),
                all(r["paper"]["manipulability_change_percent"] > 0 for r in mn),
                ", ".join(f"{r['profile']} +{r['manipulability_change_percent']:.2f}% "
                          f"(paper +{r['paper']['manipulability_change_percent']}%)" for r in mn))
        if en and mn:
            add(f"{case}: every energy-optimal motion uses less energy than the manipulability-optimal one "
                "of the same family",
                all(known(_get(rows, case, "energy", r["profile"]))
                    and _get(rows, case, "energy", r["profile"])["energy_J"] < r["energy_J"] for r in mn),
                all(_get(rows, case, "energy", r["profile"])["paper"]["energy_J"] < r["paper"]["energy_J"] for r in mn),
                "")
        base = _get(rows, case, "energy", "none") or _get(rows, case, "manipulability", "none")
        if base and en:
            add(f"{case}: the nominal motion has the lowest manipulability index of the energy table",
                all(r["manipulability_index"] > base["manipulability_index"] for r in en),
                all(r["paper"]["manipulability_index"] > base["paper"]["manipulability_index"] for r in en),
                f"nominal {base['manipulability_index']:.4f} (paper {base['paper']['manipulability_index']})")
    if {"paper-tc1", "paper-tc2"} <= set(cases):
        def best(case):
            en = [r for r in rows if r["test_case"] == case and r["objective"] == "energy" and r["profile"] != "none"]
            return (max((r["saving_percent"] for r in en if known(r)), default=float("nan")),
                    max(r["paper"]["saving_percent"] for r in en))

        (o1, p1), (o2, p2) = best("paper-tc1"), best("paper-tc2")
        add("test case 2 saves less energy than test case 1 (best profile)", o2 < o1, p2 < p1,
            f"ours {o1:.2f}% vs {o2:.2f}%, paper {p1}% vs {p2}%")
    return out


def _fmt(x, spec, suffix=""):
    return "-" if x is None else f"{x:{spec}}{suffix}"


def _energy_cell(r) -> str:
    p = _fmt(r["paper"]["energy_J"], ".1f")
    return f"infeasible ({p})" if r.get("energy_J") is None else f"{r['energy_J']:.2f} ({p})"


def _saving_cell(r) -> str:
    if r["profile"] == "none":
        return "-"
    p = _fmt(r["paper"]["saving_percent"], ".2f", " %")
    return f"infeasible ({p})" if r.get("saving_percent") is None else f"{r['saving_percent']:.2f} % ({p})"


def params_header(task, profiles) -> str:
    """The header of a table's parameter column: the order of each family's parameters
    (:func:`jaxenergy.taskfile.param_names`), families of the same order together, e.g.
    ``Parameters [rad] (constant: pitch, yaw; linear, trapezoidal: pitch0, pitch_f, yaw0, yaw_f)``."""
    groups: dict = {}
    for profile in dict.fromkeys(profiles):
        names = tuple(param_names(task, profile))
        if names:  # "none" has no parameters
            groups.setdefault(names, []).append(profile)
    order = "; ".join(f"{', '.join(kinds)}: {', '.join(names)}" for names, kinds in groups.items())
    return f"Parameters [rad] ({order})" if order else "Parameters [rad]"


def markdown(result) -> str:
    """The four tables shaped like the paper's (ours beside the paper's) and the findings; each
    parameter column names its order (:func:`params_header`)."""
    rows = result["rows"]
    lines = ["# Tables 5-8 reproduced", "",
             "Ours beside the paper's published numbers (in parentheses). Energy [J] of the UR5 model of "
             "Tables 1-4; saving = 100 (E_nominal - E) / E_nominal; manipulability index = time integral "
             "of m(q) [s]; Delta = change of the manipulability index. Absolute energies differ from the "
             "paper's (see docs/model.md); compare savings.", ""]
    if result.get("tool"):
        lines += [f"The UR5 carries a tool: {', '.join(f'{k} = {v}' for k, v in result['tool'].items())} "
                  "(TCP [m, rad], payload [kg], its centre of mass [m] and inertia [kg m^2]).", ""]
    titles = {5: "Energy minimization: test-case I, motion along a horizontal line.",
              6: "Manipulability maximization: test-case I, motion along a horizontal line.",
              7: "Energy minimization: test-case II, motion along a vertical line.",
              8: "Manipulability maximization: test-case II, motion along a vertical line."}
    for (case, objective), number in sorted(TABLE_NUMBER.items(), key=lambda kv: kv[1]):
        table = [r for r in rows if r["test_case"] == case and r["objective"] == objective]
        if not table:
            continue
        lines += [f"## Table {number}. {titles[number]}", ""]
        params = params_header(load_builtin(case), [r["profile"] for r in table])
        if objective == "energy":
            lines += [f"| Optimization Variables | Energy [J] | Energy Saving | Manipulability Index | {params} "
                      "| Verified |", "|---|---|---|---|---|---|"]
            for r in table:
                p = r["paper"]
                lines.append(f"| {r['label']} | {_energy_cell(r)} | {_saving_cell(r)} | "
                             f"{r['manipulability_index']:.4f} ({_fmt(p['manipulability_index'], '.4f')}) | "
                             f"{', '.join(f'{v:.4f}' for v in r['params'])} | {_verified_cell(r)} |")
        else:
            lines += ["| Optimization Variables | Manipulability Index | Delta | Energy [J] | Energy Saving | "
                      f"{params} | Verified |", "|---|---|---|---|---|---|---|"]
            for r in table:
                p = r["paper"]
                none = r["profile"] == "none"
                delta = "-" if none else f"{r['manipulability_change_percent']:.2f} % ({_fmt(p['manipulability_change_percent'], '.2f', ' %')})"
                lines.append(f"| {r['label']} | {r['manipulability_index']:.4f} ({_fmt(p['manipulability_index'], '.4f')}) | "
                             f"{delta} | {_energy_cell(r)} | {_saving_cell(r)} | "
                             f"{', '.join(f'{v:.4f}' for v in r['params'])} | {_verified_cell(r)} |")
        lines.append("")
    checked = [r["verified"] for r in rows if r.get("verified")]
    if checked:
        worst = {k: max(abs(float(v[k])) for v in checked) for k in VERIFIED_KEYS if k.startswith("max_") and k in checked[0]}
        worst["energy_rel_error"] = max(abs(float(v["energy_rel_error"])) for v in checked)
        lines += ["## Verification by simulation", "",
                  f"Every row re-simulated (`jaxenergy.verify`, backend {checked[0]['backend']}, feedforward of the "
                  f"planned torque, RK4 at the plan step): {sum(bool(v['ok']) for v in checked)} of {len(checked)} pass. "
                  "Worst over the rows: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items()) + ".", ""]
    unphysical = [r for r in rows if r.get("physical") is False]
    if unphysical:
        lines += ["## Infeasible rows", "",
                  "Singular or non-physical motions (docs/model.md, \"Singular and non-physical motions\"): no energy "
                  "and no saving are reported for them.", ""]
        lines += [f"- {r['test_case']} {r['objective']} {r['profile']}: {r['physical_note']}" for r in unphysical] + [""]
    over = [r for r in rows if r.get("within_limits") is False]
    if over:
        lines += ["## Joint limits", "",
                  "The paper does not constrain the motions to the drive limits (nor does this study, by default; "
                  "`jaxenergy optimize --enforce-limits` does). Optima outside the limits of Table 3 / the UR5 "
                  "datasheet:", ""]
        lines += [f"- {r['test_case']} {r['objective']} {r['profile']}: {r['limits_note']}" for r in over] + [""]
    lines += ["## Findings of the paper, checked", "", "| Claim | Ours | Paper | Reproduced | Detail |",
              "|---|---|---|---|---|"]
    for f in result["findings"]:
        lines.append(f"| {f['claim']} | {'yes' if f['ours'] else 'no'} | {'yes' if f['paper'] else 'no'} | "
                     f"{'yes' if f['reproduced'] else '**no**'} | {f['detail']} |")
    t = result.get("timing", {})
    c = result.get("compile", {})
    lines += ["", f"Wall time of this run {t.get('total_s', float('nan')):.1f} s (compilation {c.get('total_s', 0.0):.1f} s, "
              f"{c.get('count', 0)} kernels; a row taken from the cache in rows/ costs one exact re-evaluation of its "
              "parameters, which checks it); optimiser settings: "
              + ", ".join(f"{k}={v}" for k, v in result["optimizer_options"].items()) + ".", ""]
    if result.get("figures"):
        lines += ["## Figures", ""] + [f"- `{os.path.basename(f)}`" for f in result["figures"]] + [""]
    return "\n".join(lines)


__all__ = ["verify_study_rows", "PAPER", "PAPER_INCONSISTENCIES", "TEST_CASES", "OBJECTIVE_NAMES", "PROFILE_ROWS",
           "reproduce", "row_count", "markdown", "assess", "row_key", "code_fingerprint", "paper_numbers",
           "CACHE_SCHEMA", "ROW_SCHEMA", "content_hash", "cache_entry", "read_json_file", "load_cached_row", "cached_row_figures_problem",
           "params_header"]
