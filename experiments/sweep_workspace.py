"""Workspace sweep: the saving of one profile family over thousands of straight-line tasks.

Every task is test case 1 moved and turned: a straight line of TC1's length (1 m) and timing
(0.75 s, 0.15 s ramps), TC1's nominal tool orientation, pitch and yaw free within +/- 20 deg,
from a random midpoint (uniform in a ball of radius ``MID_RADIUS`` around the shoulder) along a
random direction (uniform on the sphere), IK branch nearest TC1's reference configuration.
A line that leaves the arm's reach sphere (:func:`jaxenergy.reach.arm_reach`) is skipped
before any computation; the others go through :func:`jaxenergy.sweep.optimize_tasks` (all
three stages of the optimiser, batched over tasks and sharded over the local devices), which
records unreachable and singular tasks with the reason.

Every task is optimised twice: with the rated limits enforced (the headline: what the arm can
run; :func:`jaxenergy.study.enforced_optima`) and unconstrained (the paper's problem), each
optimum marked when it lies on a corner of the angle box.

Writes to ``--out DIR``: ``sweep_workspace.csv`` (one row per task), ``saving_map.png`` (the
saving with the limits enforced over the workspace), ``results.md`` (the headline),
``summary.json`` (counts, saving statistics, the throughput line: tasks/s, device, load) and
``chunks/`` (finished chunks keyed by the configuration: a rerun of the same configuration
skips them, another one recomputes them). Usage::

    python experiments/sweep_workspace.py --out DIR [--quick] [--tasks N] [--family F] [--seed S]
        [--chunk C] [--batch B] [--tool FILE]

``--tool FILE``: the UR5 carries that tool ([tool] table: TCP and payload) in every task;
summary.json records it and the compile count of the run (``throughput.compiles``).

Several GPUs of one host: nothing to add (every local device is used). Several hosts: README,
"Sweeps on several GPUs or hosts".
"""

import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
LENGTH = 1.0                  # [m] TC1's line length (jaxenergy/tasks/paper-tc1.toml)
DURATION, RAMP = 0.75, 0.15   # [s] TC1's timing
DT = 1e-3                     # [s] TC1's sampling step
BOUND = math.pi / 9           # free-angle bound (+/- 20 deg, Section 4)
MID_RADIUS = 0.6              # [m] midpoints uniform in this ball around the shoulder
FAMILY = "poly5"              # the paper's best family on TC1
TASKS, CHUNK, BATCH = 2000, 250, 50
QUICK = dict(tasks=6, chunk=3)  # --quick: two chunks of three tasks, reduced optimiser (jaxenergy.study)
COLUMNS = ["index", "start_x", "start_y", "start_z", "dir_x", "dir_y", "dir_z", "nominal_J", "optimal_J",
           "saving_percent", "feasible", "nominal_feasible", "peak_joint_speed", "min_manipulability", "winner",
           "params", "status", "reason", "enforced_J", "enforced_saving_percent", "enforced_feasible",
           "enforced_status", "enforced_params", "corner", "enforced_corner"]


def draw_lines(n: int, seed: int, robot):
    """(n, 3) start points and (n, 3) unit directions, and which lines stay within reach."""
    import numpy as np

    from jaxenergy.reach import arm_reach, shoulder_point

    rng = np.random.default_rng(seed)
    S = shoulder_point(robot)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = rng.normal(size=(n, 3))
    m *= (MID_RADIUS * rng.random(n) ** (1.0 / 3.0) / np.linalg.norm(m, axis=1))[:, None]
    start = S + m - 0.5 * LENGTH * d
    reach, _ = arm_reach(robot)
    s = np.linspace(0.0, LENGTH, 41)
    dist = np.linalg.norm(start[:, None, :] + s[None, :, None] * d[:, None, :] - S, axis=2).max(axis=1)
    return start, d, dist <= reach, dist, reach


def make_task(start, direction):
    from jaxenergy.taskfile import paper_tc1
    from jaxenergy.task import Task, symmetric_bounds

    tc1 = paper_tc1()
    lower, upper = symmetric_bounds(tc1.nominal, tc1.free, BOUND)
    end = tuple(float(a + LENGTH * b) for a, b in zip(start, direction))
    return Task(start=tuple(float(x) for x in start), end=end, duration=DURATION, ramp=RAMP, nominal=tc1.nominal,
                free=tc1.free, lower=lower, upper=upper, dt=DT, ik_reference=tc1.ik_reference, name="workspace")


def run_chunk(indices, start, direction, ok, dist, reach, family, opt, batch, robot=None):
    """The rows of one chunk: the geometric pre-filter, then the batched optimisation on ``robot``
    (None: the UR5), unconstrained and with the rated limits enforced (:func:`jaxenergy.study.result_row`)."""
    from jaxenergy.sweep import optimize_tasks

    rows = {}
    todo = [i for i in indices if ok[i]]
    for i in indices:
        if not ok[i]:
            rows[i] = dict(status="unreachable", reason=f"the line reaches {dist[i]:.4f} m from the shoulder, "
                                                         f"beyond the arm's reach of {reach:.4f} m")
    if todo:
        tasks = [make_task(start[i], direction[i]) for i in todo]
        res = optimize_tasks(tasks, family, robot=robot, opt=opt, chunk=batch)
        enforced = study.enforced_optima(tasks, family, opt, batch, robot=robot)
        for j, i in enumerate(todo):
            rows[i] = {k: v for k, v in study.result_row(res, j, enforced[j], tasks[j]).items() if k in COLUMNS}
    out = []
    for i in indices:
        r = dict.fromkeys(COLUMNS, "")
        r.update(index=i, **{f"start_{a}": f"{start[i][k]:.6f}" for k, a in enumerate("xyz")},
                 **{f"dir_{a}": f"{direction[i][k]:.6f}" for k, a in enumerate("xyz")})
        r.update(rows[i])
        if r["status"] != "ok":
            r["feasible"] = r["nominal_feasible"] = ""
        out.append(r)
    return out


def saving_map(rows, path, family):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from jaxenergy.study import save_figure

    ok = [r for r in rows if r["status"] == "ok" and r["enforced_saving_percent"] not in ("", "nan")]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    if ok:
        mid = np.array([[float(r[f"start_{a}"]) + 0.5 * LENGTH * float(r[f"dir_{a}"]) for a in "xyz"] for r in ok])
        sav = np.array([float(r["enforced_saving_percent"]) for r in ok])
        feas = np.array([r["enforced_status"] == "feasible" for r in ok])
        lo, hi = np.percentile(sav, [2, 98]) if len(sav) > 4 else (sav.min(), sav.max())
        for ax, (i, j, lab) in zip(axes, ((0, 1, "x-y (top view)"), (0, 2, "x-z (front view)"))):
            sc = ax.scatter(mid[~feas, i], mid[~feas, j], c=sav[~feas], s=10, cmap="viridis", vmin=lo, vmax=hi,
                            marker="o", linewidths=0)
            ax.scatter(mid[feas, i], mid[feas, j], c=sav[feas], s=22, cmap="viridis", vmin=lo, vmax=hi,
                       marker="s", edgecolors="k", linewidths=0.6)
            ax.set_xlabel("midpoint " + "xyz"[i] + " [m]")
            ax.set_ylabel("midpoint " + "xyz"[j] + " [m]")
            ax.set_title(lab)
            ax.set_aspect("equal")
        fig.colorbar(sc, ax=axes, label=f"saving of {family}, limits enforced [%]")
    n_feas = int(sum(r["enforced_status"] == "feasible" for r in ok))
    fig.suptitle(f"Workspace sweep ({family}): saving with the rated limits enforced, {len(ok)} of {len(rows)} tasks "
                 f"with a physical nominal motion; squares: the {n_feas} optima within the limits", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)


def summarise(rows, family, tput, args, key, argv):
    import numpy as np

    status = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    ok = [r for r in rows if r["status"] == "ok"]
    sav = np.array([float(r["saving_percent"]) for r in ok if r["saving_percent"] not in ("", "nan")])
    stats = {}
    if sav.size:
        stats = {"mean": float(sav.mean()), "median": float(np.median(sav)), "min": float(sav.min()),
                 "max": float(sav.max()), "p10": float(np.percentile(sav, 10)), "p90": float(np.percentile(sav, 90))}
    return {"family": family, "tasks": len(rows), "tool": study.tool_record(args), "status": status,
            "with_saving": int(sav.size),
            "headline": study.headline([dict(r, family=family) for r in rows])[family] if ok else {},
            "saving_percent": stats,
            "optimum_feasible": sum(r["feasible"] == "True" for r in ok),
            "nominal_feasible": sum(r["nominal_feasible"] == "True" for r in ok),
            "config": {"length_m": LENGTH, "duration_s": DURATION, "ramp_s": RAMP, "dt_s": DT, "bound_rad": BOUND,
                       "mid_radius_m": MID_RADIUS, "seed": args.seed, "quick": args.quick},
            "config_key": key, "throughput": tput, "command": study.command_line("sweep_workspace.py", argv)}


def parser():
    p = study.StudyParser(prog="sweep_workspace.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    study.add_tool_argument(p)
    p.add_argument("--quick", action="store_true", help="six tasks, reduced optimiser (the test suite's run)")
    p.add_argument("--tasks", type=study.positive_int, default=None, help=f"tasks to draw (default {TASKS})")
    p.add_argument("--family", default=FAMILY)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=study.positive_int, default=None, help=f"tasks per chunk file (default {CHUNK})")
    p.add_argument("--batch", type=study.positive_int, default=None, help=f"tasks per compiled call (default {BATCH})")
    return p


def check(args):
    study.check_family(args.family)


def work(args, argv):
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.programs import CompileCounter
    from jaxenergy.robot import default_robot
    from jaxenergy.results import atomic_write, write_json
    from jaxenergy.sweep import init_distributed, process_share, throughput

    init_distributed()
    n = args.tasks if args.tasks is not None else (QUICK["tasks"] if args.quick else TASKS)
    chunk = args.chunk if args.chunk is not None else (QUICK["chunk"] if args.quick else CHUNK)
    batch = args.batch if args.batch is not None else (study.QUICK_BATCH if args.quick else BATCH)
    opt = study.quick_optimizer() if args.quick else OptimizerOptions()
    key = study.config_key("sweep_workspace", {
        "tasks": n, "chunk": chunk, "batch": batch, "family": args.family, "seed": args.seed,
        "optimizer": opt.to_dict(), "columns": COLUMNS, "tool": study.tool_record(args),
        "task_set": {"length_m": LENGTH, "duration_s": DURATION, "ramp_s": RAMP, "dt_s": DT, "bound_rad": BOUND,
                     "mid_radius_m": MID_RADIUS}})
    robot = study.tool_robot(None, args)
    start, direction, ok, dist, reach = draw_lines(n, args.seed, default_robot(robot))
    store = study.ChunkStore(os.path.join(args.out, "chunks"), COLUMNS, key)
    n_chunks = -(-n // chunk)
    sizes = [min(chunk, n - c * chunk) for c in range(n_chunks)]
    mine = process_share(n_chunks)
    todo = [c for c in mine if not store.done(c, sizes[c])]
    bar = study.progress_bar(sum(sizes[c] for c in todo), f"workspace sweep ({args.family})", "task")
    t0, computed, first_s = time.perf_counter(), 0, None
    with CompileCounter() as compiles:
        for c in todo:
            idx = list(range(c * chunk, min(n, (c + 1) * chunk)))
            tc = time.perf_counter()
            store.save(c, run_chunk(idx, start, direction, ok, dist, reach, args.family, opt, batch, robot))
            if first_s is None:
                first_s = time.perf_counter() - tc
            computed += len(idx)
            bar.update(len(idx))
    bar.close()
    wall = time.perf_counter() - t0
    tput = throughput(computed, wall)
    tput["compiles"] = compiles.as_dict()   # the XLA programs compiled by the run and their seconds
    tput["reachable_fraction_prefilter"] = float(ok.mean())
    tput["first_chunk_s"] = first_s
    if len(todo) > 1:  # the later chunks: the rate once every kernel is compiled
        later = sum(sizes[c] for c in todo[1:])
        tput["steady_tasks_per_s"] = later / (wall - first_s) if wall > first_s else math.nan
    tput["chunks_skipped_resume"] = len(mine) - len(todo)
    if len(mine) < n_chunks:  # several processes: process 0 merges once every chunk is on disk
        from jax.experimental import multihost_utils
        multihost_utils.sync_global_devices("sweep_workspace chunks done")
        import jax
        if jax.process_index() != 0:
            return 0
    tput = study.kept_throughput(args.out, key, computed, tput)
    if computed == 0:
        tput = dict(tput, chunks_skipped_resume=len(mine))
    rows = store.rows(sizes)
    study.write_csv(os.path.join(args.out, "sweep_workspace.csv"), rows, COLUMNS)
    saving_map(rows, os.path.join(args.out, "saving_map.png"), args.family)
    summary = summarise(rows, args.family, tput, args, key, argv)
    write_json(os.path.join(args.out, "summary.json"), summary)
    if summary["headline"]:
        atomic_write(os.path.join(args.out, "results.md"), study.headline_markdown(
            "Workspace sweep: the saving over straight-line tasks", {args.family: summary["headline"]}))
    print(json.dumps({k: summary[k] for k in ("tasks", "status", "saving_percent", "throughput")}, default=str))
    return 0


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv), check)


if __name__ == "__main__":
    sys.exit(main())
