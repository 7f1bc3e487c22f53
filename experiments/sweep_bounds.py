"""Bounds sweep: nominal and optimal energy, saving and feasibility of each profile family
against the bound of the free angles, +/-5 to +/-45 degrees about the nominal orientation.

Each test case is run with pitch and yaw free within ``+/- b`` for every b of ``BOUNDS_DEG``,
everything else as the paper specifies. All bounds of a test case are optimised at once
(:func:`jaxenergy.sweep.optimize_tasks`: the tasks differ only in their bound leaves, one
compile serves them all). A bound whose box leaves the arm's reachable set shows as
``unreachable`` or ``singular`` with the reason, or as an optimum beyond a limit.

Every point is optimised twice: with the rated limits enforced (the headline: what the arm can
run) and unconstrained (the paper's problem), each optimum marked when it lies on a corner of
the angle box (:func:`jaxenergy.study.headline`).

Writes ``DIR/sweep_bounds.csv``, ``DIR/sweep_bounds.png``, ``DIR/results.md`` (the headline)
and ``DIR/summary.json``;
finished (test case, family) parts are kept in ``DIR/chunks``, keyed by the configuration (a rerun
of the same configuration skips them, another one recomputes them). Usage::

    python experiments/sweep_bounds.py --out DIR [--quick] [--tool FILE]
"""

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
CASES = ("paper-tc1", "paper-tc2")
BOUNDS_DEG = (5, 10, 15, 20, 25, 30, 35, 40, 45)
FAMILIES = ("constant", "linear", "trapezoidal", "poly3", "poly5")
QUICK = dict(cases=("paper-tc1",), bounds=(10, 20), families=("poly5",))
BATCH = 9             # tasks per compiled call (all bounds of a test case in one)


def bounded(task, bound_deg):
    """The task with its free angles within +/- bound_deg of the nominal."""
    from jaxenergy.task import symmetric_bounds

    lower, upper = symmetric_bounds(task.nominal, task.free, math.radians(bound_deg))
    return task.replace(lower=lower, upper=upper)


def parser():
    p = study.StudyParser(prog="sweep_bounds.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    study.add_tool_argument(p)
    p.add_argument("--quick", action="store_true", help="test case 1, two bounds, poly5, reduced optimiser")
    return p


def work(args, argv):
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.results import write_json
    from jaxenergy.sweep import throughput

    cases = QUICK["cases"] if args.quick else CASES
    bounds = QUICK["bounds"] if args.quick else BOUNDS_DEG
    families = QUICK["families"] if args.quick else FAMILIES
    opt, batch = (study.quick_optimizer(), study.QUICK_BATCH) if args.quick else (OptimizerOptions(), BATCH)
    columns = ["task", "bound_deg"] + study.RESULT_COLUMNS
    key = study.config_key("sweep_bounds", {"cases": cases, "bounds_deg": bounds, "families": families,
                                            "optimizer": opt.to_dict(), "batch": batch, "columns": columns,
                                            "tool": study.tool_record(args)})
    rows, computed, wall = study.sweep_variants(args.out, columns, cases, families, bounds, bounded,
                                                lambda b, t: {"bound_deg": f"{b:g}"}, opt, batch, "bounds sweep", key,
                                                study.tool_robot(None, args))
    head = study.write_variant_sweep(args.out, "sweep_bounds", rows, columns, "bound_deg",
                                     "bound of pitch and yaw [+/- deg]", "Saving against the bound of the free angles",
                                     "Bounds sweep")
    write_json(os.path.join(args.out, "summary.json"),
               {"cases": list(cases), "bounds_deg": list(bounds), "families": list(families), "rows": len(rows),
                "tool": study.tool_record(args), "headline": head,
                "config_key": key, "throughput": study.kept_throughput(args.out, key, computed, throughput(computed, wall)),
                "command": study.command_line("sweep_bounds.py", argv)})
    print(f"{len(rows)} rows, {wall:.0f} s -> {args.out}/sweep_bounds.csv")
    return 0


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv))


if __name__ == "__main__":
    sys.exit(main())
