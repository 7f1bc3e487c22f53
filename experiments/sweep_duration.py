"""Duration sweep: nominal and optimal energy, saving and feasibility of each profile family
against the task's duration (0.4 to 3 s), the speed law's ramps scaled with it.

Each test case is run at every duration T of ``DURATIONS`` with ramp ``T * ramp0 / T0`` (the
paper's ratio: TC1 0.15 / 0.75, TC2 0.312 / 1.25), the path, orientation, bounds and 1 ms step
unchanged. Every family is optimised for every duration at once
(:func:`jaxenergy.sweep.optimize_tasks`: stages 1-2 on each task's screening grid, the same
size for every duration, so one compile serves them; stage 3 on each task's own grid, grouped
by sample count). The full mode also times the two ways of batching the nominal energies of
tasks of different lengths (:func:`jaxenergy.sweep.nominal_energies` ``group`` and ``pad``).

Every point is optimised twice: with the rated limits enforced (the headline: what the arm can
run) and unconstrained (the paper's problem), each optimum marked when it lies on a corner of
the angle box (:func:`jaxenergy.study.headline`).

Writes ``DIR/sweep_duration.csv``, ``DIR/sweep_duration.png``, ``DIR/results.md`` (the
headline) and ``DIR/summary.json``;
finished (test case, family) parts are kept in ``DIR/chunks``, keyed by the configuration (a rerun
of the same configuration skips them, another one recomputes them). Usage::

    python experiments/sweep_duration.py --out DIR [--quick] [--tool FILE]
"""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
CASES = ("paper-tc1", "paper-tc2")
DURATIONS = tuple(round(0.4 + 0.2 * k, 3) for k in range(14))   # 0.4, 0.6, ..., 3.0 s
FAMILIES = ("constant", "linear", "trapezoidal", "poly3", "poly5")
QUICK = dict(cases=("paper-tc1",), durations=(0.6, 0.75), families=("poly5",))
BATCH = 14            # tasks per compiled call (all durations of a test case in one)


def scaled(task, duration):
    """The task in ``duration`` seconds, ramps scaled by the same factor, 1 ms step kept."""
    from jaxenergy.task import Task

    f = duration / float(task.duration)
    return Task(start=task.start, end=task.end, duration=duration, ramp=float(task.ramp) * f, nominal=task.nominal,
                free=task.free, lower=task.lower, upper=task.upper, dt=task.dt, ik_reference=task.ik_reference,
                name=task.name)


def time_nominal_modes(tasks, robot=None):
    """Seconds (compile included, and a second call: run only) of both batching modes, and their agreement."""
    import numpy as np

    from jaxenergy.sweep import nominal_energies

    out, values = {}, {}
    for mode in ("group", "pad"):
        t0 = time.perf_counter()
        values[mode] = nominal_energies(tasks, robot, mode=mode, chunk=len(tasks))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        nominal_energies(tasks, robot, mode=mode, chunk=len(tasks))
        out[mode] = {"first_call_s": first, "second_call_s": time.perf_counter() - t0,
                     "compiles": len({t.samples for t in tasks}) if mode == "group" else 1}
    out["max_relative_difference"] = float(np.max(np.abs(values["group"] - values["pad"]) / np.abs(values["group"])))
    out["samples"] = [t.samples for t in tasks]
    return out


def parser():
    p = study.StudyParser(prog="sweep_duration.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    study.add_tool_argument(p)
    p.add_argument("--quick", action="store_true", help="test case 1, two durations, poly5, reduced optimiser")
    return p


def work(args, argv):
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.results import write_json
    from jaxenergy.sweep import throughput
    from jaxenergy.taskfile import resolve_task

    cases = QUICK["cases"] if args.quick else CASES
    durations = QUICK["durations"] if args.quick else DURATIONS
    families = QUICK["families"] if args.quick else FAMILIES
    opt, batch = (study.quick_optimizer(), study.QUICK_BATCH) if args.quick else (OptimizerOptions(), BATCH)
    columns = ["task", "duration_s", "ramp_s", "samples"] + study.RESULT_COLUMNS
    key = study.config_key("sweep_duration", {"cases": cases, "durations_s": durations, "families": families,
                                              "optimizer": opt.to_dict(), "batch": batch, "columns": columns,
                                              "tool": study.tool_record(args)})
    rows, computed, wall = study.sweep_variants(
        args.out, columns, cases, families, durations, scaled,
        lambda T, t: {"duration_s": f"{T:g}", "ramp_s": f"{float(t.ramp):.6g}", "samples": t.samples},
        opt, batch, "duration sweep", key, study.tool_robot(None, args))
    head = study.write_variant_sweep(args.out, "sweep_duration", rows, columns, "duration_s",
                                     "duration T [s] (ramps scaled)", "Saving against the task's duration",
                                     "Duration sweep")
    summary = {"cases": list(cases), "durations_s": list(durations), "families": list(families),
               "rows": len(rows), "tool": study.tool_record(args), "headline": head, "config_key": key,
               "throughput": study.kept_throughput(args.out, key, computed, throughput(computed, wall)),
               "command": study.command_line("sweep_duration.py", argv)}
    if not args.quick:
        summary["nominal_batching"] = {c: time_nominal_modes([scaled(resolve_task(c), T) for T in durations],
                                                          study.tool_robot(None, args))
                                       for c in cases}
    write_json(os.path.join(args.out, "summary.json"), summary)
    print(f"{len(rows)} rows, {wall:.0f} s -> {args.out}/sweep_duration.csv")
    return 0


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv))


if __name__ == "__main__":
    sys.exit(main())
