"""Throughput of the jaxenergy pipeline, with its anchors measured in the same run.

Times, for K candidates x N samples (K in 1, 64, 1024, 16384; N = 751 of test-case 1):

* ``pipeline``: the full per-sample pipeline of :func:`jaxenergy.metrics.evaluate`
  (profile -> tool pose -> IK -> qd, qdd -> RNEA -> drive -> power -> energy, plus the
  manipulability figures), float64 and float32, candidates in chunks (``lax.map``) so that
  any K runs in bounded memory;
* ``grad``: ``jax.value_and_grad`` of the smoothed energy
  (:func:`jaxenergy.metrics.candidate_energy`) with respect to every candidate's profile
  parameters, reverse mode (what ``jax.grad`` gives a user) and forward mode (``jacfwd``);
* anchors: Pinocchio (CPU only, float64, the model of ``scripts/pin_reference.py``):
  ``pin.rnea`` called per sample from a Python loop (what a Python user does today), its
  batched multi-threaded ``pin.rneaInParallel`` over a ``pin.ModelPool`` (1 thread and every
  core), and ``pin.computeRNEADerivatives`` per sample (the figure for the gradients; pinocchio
  4.1.0 binds no parallel form of it); MJX ``mjx.inverse`` batched with ``vmap``; and our
  :func:`jaxenergy.dynamics.rnea` alone under ``vmap`` (a (B, 6) torque array out).
* check: the energy every timed kernel (each dtype and K) returns for two candidates (the
  nominal orientation and a random poly5 profile) against an independent float64 reference:
  Pinocchio ``pin.rnea`` torques on the library's joint trajectory of that candidate, then the
  drive and electrical law of docs/model.md (Eqs. 1-6) in a plain Python loop; the joint
  trajectory itself is checked against the task (Pinocchio's tool pose, central differences).
  Tolerance 1e-9 relative for float64 kernels, 1e-5 for float32. A failed check makes the
  run exit with status 1 and ``"check_ok": false``: a wrong kernel is never reported as fast.
  Without Pinocchio (e.g. a GPU machine) the nominal candidate is checked against the pinned
  ``TC1_NOMINAL_ENERGY`` and the other against the library's unfused RNEA with the same
  NumPy drive law; ``check_reference`` says which was used.

Every timing: compile separate from run (``jit(...).lower(...).compile()``), the output
blocked on, the first run dropped, the median (and min) of the rest. Also: the device kind,
XLA's FLOP count of one sample (cost analysis of the compiled pipeline) and the fraction of
the device's peak it reaches, peak memory, the load average (the 2-core CPU is shared),
and the wall time of ``jaxenergy reproduce`` (20 optimisations, compile included).

Usage:
  python scripts/bench.py [--quick] [--json] [--ks 1,64,1024,16384] [--dtypes float64,float32]
                          [--repeats 5] [--chunk C] [--grad-chunk C] [--no-anchors] [--no-grad]
                          [--reproduce] [--paths]

``--paths``: the float64 pipeline at the largest K on a task of each path kind with test-case
1's duration, sampling, orientation and IK reference (:data:`PATH_ROWS`), each as a ratio of
the line's cost.

``--quick`` (about a minute on the quiet 2-core CPU): K = 64, float64 and float32, small anchor
batches, the gradients (every Robot leaf of one candidate; the profile parameters of K = 64,
reverse mode), no reproduce. ``--json`` prints one JSON object
(the keys of the summary first); otherwise a readable report.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# JAXENERGY_BENCH_ROOT: time another copy of the package (e.g. an older commit) with this script
sys.path.insert(0, os.environ.get("JAXENERGY_BENCH_ROOT") or ROOT)

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

# Peak arithmetic throughput (no tensor cores) [FLOP/s], vendor data sheets:
#   NVIDIA H100 Tensor Core GPU datasheet (2023): SXM5 FP64 34 TFLOPS, FP32 67 TFLOPS;
#   PCIe FP64 26, FP32 51. NVIDIA H200 datasheet (2024): FP64 34, FP32 67.
GPU_PEAK = {
    "H100 PCIe": {"float64": 26e12, "float32": 51e12},
    "H100": {"float64": 34e12, "float32": 67e12},
    "H200": {"float64": 34e12, "float32": 67e12},
}


# paper-tc1, nominal orientation, exact model: the value of the plain (pre-fusion) kernels at
# commit a823902 (speed law clamped with where); the fused kernels must reproduce it to 1e-12.
TC1_NOMINAL_ENERGY = 82.2183533434481


def cpu_peak():
    """Nominal peak of this CPU: cores x clock x SIMD lanes x 2 (FMA) x FMA ports.

    AVX-512 CPUs (Xeon Scalable): 2 FMA ports of 512 bits; AVX2: 2 ports of 256 bits.
    The clock is ``cpu MHz`` of /proc/cpuinfo (nominal; turbo not counted).
    """
    info = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
    mhz = [float(line.split(":")[1]) for line in info.splitlines() if line.startswith("cpu MHz")]
    ghz = (mhz[0] / 1000.0) if mhz else 2.0
    flags = next((line for line in info.splitlines() if line.startswith("flags")), "")
    bits = 512 if " avx512f" in flags else 256 if " avx2" in flags else 128
    cores = os.cpu_count() or 1
    per_cycle64 = bits // 64 * 2 * 2
    model = next((line.split(":")[1].strip() for line in info.splitlines() if line.startswith("model name")), "?")
    return {"float64": cores * ghz * 1e9 * per_cycle64, "float32": cores * ghz * 1e9 * per_cycle64 * 2,
            "basis": f"{cores} cores x {ghz:.2f} GHz x {bits}-bit FMA x 2 ports ({model}, nominal clock)"}


def device_info(jax):
    d = jax.devices()[0]
    kind = d.device_kind
    if d.platform == "cpu":
        peak = cpu_peak()
        model = peak["basis"].split("(", 1)[-1].rsplit(",", 1)[0]
        kind = f"cpu: {model} ({os.cpu_count()} cores)"
    else:
        peak = None
        for name in sorted(GPU_PEAK, key=len, reverse=True):
            if name.lower() in kind.lower():
                peak = dict(GPU_PEAK[name], basis=f"NVIDIA {name} datasheet, non-tensor FP64/FP32")
                break
    return {"platform": d.platform, "device": kind, "device_count": jax.device_count(), "peak": peak}


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def block(jax, out):
    jax.block_until_ready(out)
    return out


def timed(jax, fn, args, repeats, budget_s=8.0):
    """Compile, run once (dropped), then median/min of up to ``repeats`` timed runs."""
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    compiled = lowered.compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    block(jax, compiled(*args))
    first = time.perf_counter() - t0
    n = max(2, min(repeats, int(budget_s / max(first, 1e-6))))
    times, cpu = [], []
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        block(jax, compiled(*args))
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else (cost or {})
    mem = compiled.memory_analysis()
    mem_bytes = None
    if mem is not None:
        mem_bytes = int(getattr(mem, "temp_size_in_bytes", 0) + getattr(mem, "argument_size_in_bytes", 0)
                        + getattr(mem, "output_size_in_bytes", 0))
    out = compiled(*args)
    block(jax, out)
    timed.last_output = out
    timed.last_compiled = compiled
    return {"compile_s": compile_s, "first_s": first, "run_s": median(times), "run_min_s": min(times),
            "cpu_s": median(cpu), "runs": n, "flops": float(cost.get("flops", float("nan"))),
            "transcendentals": float(cost.get("transcendentals", float("nan"))), "xla_buffer_bytes": mem_bytes}


def device_peak_bytes(jax):
    try:
        stats = jax.devices()[0].memory_stats() or {}
        return stats.get("peak_bytes_in_use")
    except Exception:  # noqa: BLE001 - CPU devices have no memory stats
        return None


def max_rss_bytes():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


# ----------------------------------------------------------------------------- kernels


def chunked(jax, f, x, chunk):
    """``vmap(f)(x)`` for a (K, ...) batch, ``lax.map`` over chunks of ``chunk`` when K > chunk."""
    k = x.shape[0]
    if k <= chunk:
        return jax.vmap(f)(x)
    return jax.lax.map(f, x, batch_size=chunk)


def pipeline_fn(jax, jnp, task, kind, dtype, chunk):
    from jaxenergy.metrics import evaluate
    from jaxenergy.profiles import orientation

    def run(robot, params):
        return chunked(jax, lambda p: evaluate(robot, task, orientation(task, kind, p), dtype=dtype), params, chunk)

    return run


PATH_ROWS = {
    # tasks of paper-tc1's duration, ramp, sampling, orientation and IK reference, near its line
    "line": {},
    "line double_s": dict(law="double_s", jerk_time=0.05),
    "polyline": dict(kind="polyline", points=((-0.5, 0.5, 0.3), (0.0, 0.55, 0.3), (0.5, 0.5, 0.3)), blend=0.05),
    "arc": dict(kind="arc", points=((-0.5, 0.5, 0.3), (0.0, 0.6, 0.3), (0.5, 0.5, 0.3))),
    "spline": dict(kind="spline", points=((-0.5, 0.5, 0.3), (-0.25, 0.53, 0.32), (0.0, 0.55, 0.3),
                                          (0.25, 0.53, 0.28), (0.5, 0.5, 0.3))),
    "points (50 rows)": dict(kind="points", points=tuple((x, 0.5 + 0.05 * (1 - (2 * x) ** 2), 0.3 + 0.02 * x)
                                                         for x in [-0.5 + i / 49 for i in range(50)])),
}
"""Path kinds timed by ``--paths`` (samples/s of the pipeline, each against the line)."""


def path_tasks(base):
    """The :data:`PATH_ROWS` tasks built from paper-tc1 (validated)."""
    import dataclasses

    from jaxenergy.taskfile import validate_task
    return {label: validate_task(dataclasses.replace(base, name=f"bench-{label.split()[0]}", **kw))
            for label, kw in PATH_ROWS.items()}


def grad_fn(jax, jnp, task, kind, dtype, chunk, mode):
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.metrics import candidate_energy
    from jaxenergy.profiles import orientation

    smooth = EnergyOptions().smooth(temperature=0.5, sign_eps=0.05)

    def energy(robot, p):
        return candidate_energy(robot, task, orientation(task, kind, p), smooth, dtype=dtype)

    def one_chunk(robot, ps):
        if mode == "reverse":
            def total(ps_):
                e = jax.vmap(lambda p: energy(robot, p))(ps_)
                return jnp.sum(e), e
            (_, e), g = jax.value_and_grad(total, has_aux=True)(ps)
            return e, g
        # forward mode: one tangent per parameter, all in the same fused pass
        g, e = jax.vmap(jax.jacfwd(lambda p: (energy(robot, p), energy(robot, p)), has_aux=True))(ps)
        return e, g

    def run(robot, params):
        k, p = params.shape
        if k <= chunk:
            return one_chunk(robot, params)
        e, g = jax.lax.map(lambda ps: one_chunk(robot, ps), params.reshape(k // chunk, chunk, p))
        return e.reshape(k), g.reshape(k, p)

    return run


def robot_grad_anchor(jax, jnp, np, robot, task, kind, repeats, budget):
    """The README's example: reverse-mode gradient of the smoothed energy of one candidate with
    respect to every Robot leaf, compile apart, beside the forward pass of the same candidate."""
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.metrics import evaluate
    from jaxenergy.profiles import nominal_params, orientation

    smooth = EnergyOptions().smooth(temperature=0.5)
    params = jnp.asarray(nominal_params(task, kind))

    def energy(r):
        return evaluate(r, task, orientation(task, kind, params), smooth).energy

    g = timed(jax, jax.grad(energy), (robot,), repeats, budget)
    f = timed(jax, energy, (robot,), repeats, budget)
    leaves = sum(int(np.size(x)) for x in jax.tree_util.tree_leaves(robot))
    return {"scalars": leaves, "compile_s": g["compile_s"], "run_s": g["run_s"],
            "forward_compile_s": f["compile_s"], "forward_run_s": f["run_s"],
            "grad_over_forward_rate": f["run_s"] / g["run_s"], "kind": kind, "N": task.samples}


def random_params(np, task, kind, k, dtype, seed=0):
    from jaxenergy.profiles import param_bounds

    lo, hi = (np.asarray(b) for b in param_bounds(task, kind))
    return np.random.default_rng(seed).uniform(lo, hi, size=(k, lo.size)).astype(dtype)


def random_states(np, b, dtype, seed=1):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (b, 6))
    qd = rng.uniform(-np.pi, np.pi, (b, 6))
    qdd = rng.uniform(-10.0, 10.0, (b, 6))
    return q.astype(dtype), qd.astype(dtype), qdd.astype(dtype)


# ----------------------------------------------------------------------------- independent check
#
# The energies the benchmarked kernels return are compared with a reference computed here,
# independently of the kernels' RNEA, drive, electrical model and reduction: Pinocchio's
# ``pin.rnea`` on the library's joint trajectory of the same candidate, then the drive and
# electrical law of docs/model.md (Eqs. 1-6) in a plain Python loop, float64. The joint
# trajectory itself is checked too: Pinocchio's tool pose against the task's straight line
# (trapezoidal law, NumPy) and the profile's orientation, and qd, qdd against central
# differences of q, qd. A run whose check fails exits non-zero with ``"check_ok": false``.

# relative tolerance of a kernel's energy against the float64 reference, per kernel dtype
CHECK_RTOL = {"float64": 1e-9, "float32": 1e-5}
# the exact model's Coulomb dead band [rad/s] (docs/model.md, "Coulomb friction at rest")
REST_SPEED = 1e-4
# joint-trajectory checks: tool position [m] and rotation-matrix entries against the task;
# central differences relative to the series' peak, samples within 2.5 steps of a speed-law
# switch (where qdd jumps) and the two end samples left out (measured: 1.2e-5 / 2.3e-5)
TRAJ_POS_TOL, TRAJ_ROT_TOL, TRAJ_FD_RTOL = 1e-9, 1e-9, 1e-3


def load_pin_reference():
    """(pinocchio, scripts/pin_reference.py as a module); raises if Pinocchio is missing."""
    import pinocchio as pin

    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "pin_reference.py")
    spec = importlib.util.spec_from_file_location("pin_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return pin, mod


def reference_energy(np, robot, h, qd, qdd, tau_link, rest_speed=REST_SPEED):
    """Energy [J] of a sampled joint trajectory by docs/model.md's Eqs. 1-6, one sample at a time.

    Per joint i, on the motor side of the gear:
      tau_m = (J_m + J_r) n qdd + f_v n qd + (T_C,motor + T_C,reducer) sign(qd) + tau_link / (n eta),
    sign(qd) = 0 for |qd| <= rest_speed; I = tau_m / k_t; V = R I + k_b n qd; W = V I;
    E = trapezoid over the grid (step h, both ends) of sum_i max(W_i, 0).
    """
    f = lambda x: [float(v) for v in np.asarray(x, dtype=np.float64)]  # noqa: E731
    n, eta, jm, jr = f(robot.gear_ratio), f(robot.reducer_eta), f(robot.motor_Jm), f(robot.reducer_Jr)
    fv, tcm, tcr = f(robot.motor_fv), f(robot.motor_Tc), f(robot.reducer_Tc)
    kt, res, kb = f(robot.motor_kt), f(robot.motor_R), f(robot.motor_kb)
    drawn = []
    for w_q, a_q, tau in zip(np.asarray(qd, np.float64).tolist(), np.asarray(qdd, np.float64).tolist(),
                             np.asarray(tau_link, np.float64).tolist()):
        total = 0.0
        for i in range(len(n)):
            sign = 0.0 if abs(w_q[i]) <= rest_speed else math.copysign(1.0, w_q[i])
            tau_m = ((jm[i] + jr[i]) * n[i] * a_q[i] + fv[i] * n[i] * w_q[i] + (tcm[i] + tcr[i]) * sign
                     + tau[i] / (n[i] * eta[i]))
            current = tau_m / kt[i]
            voltage = res[i] * current + kb[i] * n[i] * w_q[i]
            total += max(voltage * current, 0.0)
        drawn.append(total)
    return h * (math.fsum(drawn) - 0.5 * (drawn[0] + drawn[-1]))


def library_trajectories(jax, jnp, np, robot, task, kind, params):
    """The library's float64 joint trajectories of candidates ``params`` (C, P), plus what the
    check compares them with: t (C, N), q, qd, qdd (C, N, n), rpy (C, N, 3), valid (C, N),
    and the library's plain (unfused) RNEA torques (C, N, n) (the fallback without Pinocchio)."""
    from jaxenergy.dynamics import rnea
    from jaxenergy.profiles import orientation

    try:
        from jaxenergy.metrics import samples
    except ImportError:  # the package's restructure moves it (same signature)
        from jaxenergy.pipeline import series as samples

    def one(rb, p):
        rpy_fn = orientation(task, kind, p)
        t, _, s = samples(rb, task, rpy_fn, dtype=jnp.float64)
        tau = jax.vmap(lambda a, b, c: rnea(rb, a, b, c))(s.q, s.qd, s.qdd)
        return t, s.q, s.qd, s.qdd, jax.vmap(rpy_fn)(t), s.valid, tau

    cached = _TRAJECTORY_FNS.get(kind)
    if cached is None or cached[0] is not task:  # one jit per (task object, profile)
        cached = _TRAJECTORY_FNS[kind] = (task, jax.jit(jax.vmap(one, in_axes=(None, 0))))
    out = cached[1](robot, jnp.asarray(params, jnp.float64))
    return [np.asarray(x) for x in out]


_TRAJECTORY_FNS = {}


def trajectory_errors(np, task, model, pin_ref, t, q, qd, qdd, rpy):
    """Largest deviations of one joint trajectory from the task it should follow.

    Tool position (Pinocchio forward kinematics) against the straight line with the
    trapezoidal speed law written here in NumPy [m]; tool rotation against Rx(yaw) Ry(pitch)
    Rz(roll) of the profile's angles (max entry difference); qd and qdd against central
    differences of q and qd, relative to the peak |qd|, |qdd|, away from the switches.
    """
    errs = {}
    T, ramp = float(task.duration), float(task.ramp)
    h = t[1] - t[0]
    if model is not None:
        rot, pos = pin_ref.tool_poses(model, q)
        v = 1.0 / (T - ramp)
        acc = v / ramp
        s = np.where(t < ramp, 0.5 * acc * t**2, np.where(t <= T - ramp, v * (t - 0.5 * ramp),
                                                          1.0 - 0.5 * acc * (T - t) ** 2))
        start, end = np.asarray(task.start, np.float64), np.asarray(task.end, np.float64)
        line = start + s[:, None] * (end - start)
        c, sn = np.cos(rpy), np.sin(rpy)
        cr, sr, cp, sp, cy, sy = c[:, 0], sn[:, 0], c[:, 1], sn[:, 1], c[:, 2], sn[:, 2]
        one, zero = np.ones_like(cr), np.zeros_like(cr)
        rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cy, -sy], -1),
                       np.stack([zero, sy, cy], -1)], -2)
        ry = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1),
                       np.stack([-sp, zero, cp], -1)], -2)
        rz = np.stack([np.stack([cr, -sr, zero], -1), np.stack([sr, cr, zero], -1),
                       np.stack([zero, zero, one], -1)], -2)
        errs["tool_position_m"] = float(np.max(np.abs(pos - line)))
        errs["tool_rotation"] = float(np.max(np.abs(rot - rx @ ry @ rz)))
    inner = t[1:-1]
    away = (np.abs(inner - ramp) > 2.5 * h) & (np.abs(inner - (T - ramp)) > 2.5 * h)
    for name, x, dx in (("qd_fd_rel", q, qd), ("qdd_fd_rel", qd, qdd)):
        fd = (x[2:] - x[:-2]) / (2.0 * h)
        errs[name] = float(np.max(np.abs(fd - dx[1:-1])[away]) / max(np.max(np.abs(dx)), 1e-300))
    return errs


def kernel_check_rows(jax, jnp, np, robot, params, dtype, k, check_params):
    """What the kernel just timed (``timed.last_output``, ``timed.last_compiled``) returned for
    the checked candidates: candidate 0 (nominal) and candidate 1 (``check_params[1]``; with
    K = 1 the compiled kernel is called once more on it alone)."""
    energy = np.asarray(timed.last_output.energy)
    p = np.asarray(params)
    rows = [{"dtype": dtype, "K": k, "candidate": "nominal", "params": p[0], "energy_J": float(energy[0])}]
    if k >= 2:
        rows.append({"dtype": dtype, "K": k, "candidate": "random1", "params": p[1], "energy_J": float(energy[1])})
    else:
        extra = jnp.asarray(np.asarray(check_params[1:2]).astype(p.dtype))
        e = np.asarray(block(jax, timed.last_compiled(robot, extra)).energy)
        rows.append({"dtype": dtype, "K": k, "candidate": "random1", "params": np.asarray(extra)[0],
                     "energy_J": float(e[0])})
    return rows


def check_energies(jax, jnp, np, robot, task, kind, rows, perturb=0.0):
    """Compare each checked kernel energy with its independent reference.

    ``rows``: dicts with ``dtype``, ``K``, ``candidate``, ``params`` (the exact parameters the
    kernel got, any dtype) and ``energy_J`` (what the kernel returned). Fills in
    ``reference_J``, ``reference``, ``rel_err``, ``rtol`` and ``ok`` and returns the check's
    summary (``ok``, ``reference``, the worst error per dtype, the trajectory checks).
    ``perturb`` multiplies the kernels' energies by ``1 + perturb`` (a self-test of the check).
    """
    try:
        pin, pin_ref = load_pin_reference()
        model = pin_ref.pin_model(robot)
        why_not = None
    except Exception as e:  # noqa: BLE001 - e.g. a GPU machine without Pinocchio
        pin = pin_ref = model = None
        why_not = f"{type(e).__name__}: {e}"
    keys, unique = [], []
    for r in rows:
        p = np.asarray(r["params"], np.float64)
        key = p.tobytes()
        if key not in keys:
            keys.append(key)
            unique.append(p)
    t, q, qd, qdd, rpy, valid, tau_lib = library_trajectories(jax, jnp, np, robot, task, kind, np.stack(unique))
    h = float(task.duration) / (task.samples - 1)
    refs, traj = [], []
    for c in range(len(unique)):
        if model is not None:
            tau = pin_ref.rnea_series(model, q[c], qd[c], qdd[c])
            label = "pinocchio rnea + numpy drive/electrical (docs/model.md Eqs. 1-6)"
            torque_diff = float(np.max(np.abs(tau - tau_lib[c])))
        else:
            tau, torque_diff = tau_lib[c], None
            label = "jaxenergy.dynamics.rnea (unfused) + numpy drive/electrical (Pinocchio not importable)"
        refs.append((reference_energy(np, robot, h, qd[c], qdd[c], tau), label))
        errs = trajectory_errors(np, task, model, pin_ref, t[c], q[c], qd[c], qdd[c], rpy[c])
        errs.update(valid=bool(np.all(valid[c])), library_vs_pinocchio_torque_Nm=torque_diff)
        errs["ok"] = bool(errs["valid"] and errs.get("tool_position_m", 0.0) <= TRAJ_POS_TOL
                          and errs.get("tool_rotation", 0.0) <= TRAJ_ROT_TOL
                          and errs["qd_fd_rel"] <= TRAJ_FD_RTOL and errs["qdd_fd_rel"] <= TRAJ_FD_RTOL)
        traj.append(errs)
    worst = {}
    for r in rows:
        c = keys.index(np.asarray(r["params"], np.float64).tobytes())
        ref, label = refs[c]
        if model is None and r["candidate"] == "nominal":
            ref, label = TC1_NOMINAL_ENERGY, "pinned TC1_NOMINAL_ENERGY (Pinocchio not importable)"
        e = float(r["energy_J"]) * (1.0 + perturb)
        rel = abs(e / ref - 1.0) if ref else float("inf")
        rtol = CHECK_RTOL.get(r["dtype"], 1e-5)
        r.update(energy_checked_J=e, reference_J=ref, reference=label, rel_err=rel, rtol=rtol,
                 ok=bool(rel <= rtol), trajectory=c)  # NaN compares False: fails
        prev = worst.get(r["dtype"], 0.0)
        worst[r["dtype"]] = prev if (prev != prev or rel <= prev) else rel  # a NaN error sticks
        r["params"] = [float(x) for x in np.asarray(r["params"]).ravel()]
    ok = bool(rows) and all(r["ok"] for r in rows) and all(x["ok"] for x in traj)
    reference = ("pinocchio" if model is not None
                 else f"pinned (nominal) + jaxenergy rnea (others); Pinocchio not importable: {why_not}")
    return {"ok": ok, "reference": reference, "max_rel_err": worst, "perturb": perturb,
            "trajectories": traj, "pin_version": getattr(pin, "__version__", None)}


# ----------------------------------------------------------------------------- anchors


def _pin_runs(fn, repeats=5):
    """Wall and CPU seconds of ``fn()``: medians of ``repeats`` runs after the first (dropped)."""
    wall, cpu = [], []
    for _ in range(repeats + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return median(wall[1:]), median(cpu[1:])


def pinocchio_anchor(np, robot, n, n_batch=None, n_deriv=None, threads=None):
    """Pinocchio on the same UR5 model (scripts/pin_reference.py), float64, CPU:

    * ``pin.rnea`` called once per sample from Python (what a Python user writes);
    * ``pin.rneaInParallel`` (one call for a (6, B) batch, OpenMP over a ``pin.ModelPool``,
      the in-place form that writes into a preallocated tau), with 1 thread and with
      ``threads`` (default: every core); the fastest is the headline;
    * ``pin.computeRNEADerivatives`` (dtau/dq, dtau/dv, dtau/da) per sample from Python, and
      ``computeRNEADerivativesInParallel`` where the bindings have it (pinocchio 4.1.0: not).

    Inputs are made before timing (one contiguous (6,) array per sample for the loops,
    measured 15-25 % faster than rows of an (n, 6) array; Fortran-ordered (6, B) for the
    batch, Pinocchio's column-major layout). ``cpu_over_wall`` is the cores actually busy.
    """
    try:
        pin, pin_ref = load_pin_reference()
    except Exception as e:  # noqa: BLE001
        return {"skipped": f"Pinocchio not available ({type(e).__name__}: {e})"}
    n_batch = n_batch or 4 * n
    n_deriv = n_deriv or max(n // 4, 100)
    threads = threads or os.cpu_count() or 1
    model = pin_ref.pin_model(robot)
    data = model.createData()
    q, qd, qdd = random_states(np, max(n, n_batch, n_deriv), np.float64)
    out = {"pin_version": pin.__version__, "samples": n}

    # per-sample loop
    ql, qdl, qddl = ([np.ascontiguousarray(x) for x in arr[:n]] for arr in (q, qd, qdd))

    def loop():
        for a, b, c in zip(ql, qdl, qddl):
            pin.rnea(model, data, a, b, c)

    t, _ = _pin_runs(loop)
    tau_ref = np.stack([np.array(pin.rnea(model, data, q[i], qd[i], qdd[i])) for i in range(8)])
    out.update(run_s=t, samples_per_s=n / t, tau0=tau_ref[0].tolist())

    # batched, multi-threaded (OpenMP) RNEA
    par = {"available": hasattr(pin, "rneaInParallel") and hasattr(pin, "ModelPool"), "samples": n_batch}
    if par["available"]:
        qb, qdb, qddb = (np.asfortranarray(x[:n_batch].T) for x in (q, qd, qdd))
        tau_b = np.zeros((model.nv, n_batch), order="F")
        for nt in sorted({1, threads}):
            pool = pin.ModelPool(model, nt)
            t, c = _pin_runs(lambda: pin.rneaInParallel(nt, pool, qb, qdb, qddb, tau_b))
            par[f"threads_{nt}"] = {"run_s": t, "samples_per_s": n_batch / t, "cpu_over_wall": c / t}
        best = max((k for k in par if k.startswith("threads_")), key=lambda k: par[k]["samples_per_s"])
        par.update(samples_per_s=par[best]["samples_per_s"], threads=int(best.split("_")[1]),
                   max_abs_diff_vs_loop_Nm=float(np.max(np.abs(tau_b[:, :8].T - tau_ref))))
    else:
        par["note"] = f"pinocchio {pin.__version__} binds no rneaInParallel/ModelPool"
    out["parallel"] = par

    # RNEA derivatives (what a gradient through the dynamics needs)
    dl = ([np.ascontiguousarray(x) for x in arr[:n_deriv]] for arr in (q, qd, qdd))
    dq, dqd, dqdd = dl

    def dloop():
        for a, b, c in zip(dq, dqd, dqdd):
            pin.computeRNEADerivatives(model, data, a, b, c)

    t, _ = _pin_runs(dloop)
    der = {"samples": n_deriv, "run_s": t, "samples_per_s": n_deriv / t,
           "outputs": "dtau/dq, dtau/dv, dtau/da (6 x 6 each)"}
    if hasattr(pin, "computeRNEADerivativesInParallel"):
        # not bound in pinocchio 4.1.0; the signature of rneaInParallel is assumed
        try:
            qb, qdb, qddb = (np.asfortranarray(x[:n_batch].T) for x in (q, qd, qdd))
            pool = pin.ModelPool(model, threads)
            t, c = _pin_runs(lambda: pin.computeRNEADerivativesInParallel(threads, pool, qb, qdb, qddb))
            der["parallel"] = {"samples": n_batch, "threads": threads, "run_s": t, "samples_per_s": n_batch / t,
                               "cpu_over_wall": c / t}
        except Exception as e:  # noqa: BLE001
            der["parallel"] = {"skipped": f"computeRNEADerivativesInParallel failed ({type(e).__name__}: {e})"}
    else:
        der["parallel"] = {"skipped": f"pinocchio {pin.__version__} binds no computeRNEADerivativesInParallel"}
    out["derivatives"] = der
    return out


def mjx_anchor(jax, jnp, np, robot, b, dtype, repeats):
    """mjx.inverse under jit(vmap) on the MJCF export of the same arm (no drive terms)."""
    try:
        from jaxenergy import simulate
        from jaxenergy.mjcf import mj_model

        model = mj_model(robot, armature=False, damping=False)
        mx = simulate.mjx_model(model, dtype)
        dx = simulate.make_data(mx)
        mjx = simulate.import_mjx()
    except Exception as e:  # noqa: BLE001
        return {"skipped": f"MJX not available ({type(e).__name__}: {e})"}
    q, qd, qdd = (jnp.asarray(x) for x in random_states(np, b, dtype))

    def run(mx, dx, q, qd, qdd):
        return jax.vmap(lambda a, c, e: mjx.inverse(mx, dx.replace(qpos=a, qvel=c, qacc=e)).qfrc_inverse)(q, qd, qdd)

    with simulate.allow_rank_promotion():
        r = timed(jax, run, (mx, dx, q, qd, qdd), repeats)
    r.update(samples=b, samples_per_s=b / r["run_s"], dtype=np.dtype(dtype).name)
    return r


def rnea_anchor(jax, jnp, np, robot, b, dtype, repeats):
    from jaxenergy.dynamics import rnea

    from jaxenergy.dynamics import rnea_tuple

    q, qd, qdd = (jnp.asarray(x) for x in random_states(np, b, dtype))
    # the public API: a (B, 6) torque array
    r = timed(jax, lambda rb, a, c, e: jax.vmap(lambda x, y, z: rnea(rb, x, y, z))(a, c, e),
              (robot, q, qd, qdd), repeats)
    # the same recursion with its torques consumed in the kernel (the mechanical power
    # sum_i tau_i qd_i, (B,) out), as inside the pipeline: XLA then fuses it into one loop
    fused = timed(jax, lambda rb, a, c, e: jax.vmap(
        lambda x, y, z: sum(t * y[i] for i, t in enumerate(rnea_tuple(rb, x, y, z))))(a, c, e),
        (robot, q, qd, qdd), repeats)
    r.update(samples=b, samples_per_s=b / r["run_s"], dtype=np.dtype(dtype).name,
             flops_per_sample=r["flops"] / b, fused_samples_per_s=b / fused["run_s"], fused=fused)
    return r


def reproduce_anchor():
    """Wall time of ``jaxenergy reproduce`` (cold cache) via scripts/bench_reproduce.py."""
    try:
        import jaxenergy.paper  # noqa: F401
    except Exception as e:  # noqa: BLE001
        return None, f"jaxenergy.paper not importable ({e})"
    script = os.path.join(ROOT, "scripts", "bench_reproduce.py")
    if not os.path.exists(script):
        return None, "scripts/bench_reproduce.py missing"
    proc = subprocess.run([sys.executable, script], capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"reproduce failed: {proc.stderr.strip().splitlines()[-1:] }"
    res = json.loads(proc.stdout)
    return res.get("reproduce_wall_s"), res


# ----------------------------------------------------------------------------- main


def summarize(results, dev, flops, load_start, t_start, jax, reproduce_s, reproduce_note):
    """The headline figures (the keys the issue asks for), ratios, memory and load."""
    def largest(rows, dt):
        """The largest-K row of a dtype (throughput at scale), fastest mode if several."""
        sel = [r for r in rows if r["dtype"] == dt]
        return max(sel, key=lambda r: (r["K"], r["samples_per_s"])) if sel else None

    p64, p32 = largest(results["pipeline"], "float64"), largest(results["pipeline"], "float32")
    g64, g32 = largest(results["grad"], "float64"), largest(results["grad"], "float32")
    pin_r = results["anchors"].get("pinocchio", {})
    mjx_r = results["anchors"].get("mjx", {})
    mjx_best = max((v.get("samples_per_s", 0.0) for v in mjx_r.values()), default=None) or None
    rnea64 = results["anchors"].get("rnea", {}).get("float64", {})
    rnea32 = results["anchors"].get("rnea", {}).get("float32", {})
    peak = dev["peak"] or {}

    def rate(row):
        return row["samples_per_s"] if row else None

    def ratio(a, b):
        return a / b if a and b else None

    def frac(row, dt):
        if row is None or dt not in peak or dt not in flops:
            return None
        return flops[dt]["flops_per_sample"] * row["samples_per_s"] / peak[dt]

    pin = pin_r.get("samples_per_s")
    pin_par = pin_r.get("parallel", {})
    pin_der = pin_r.get("derivatives", {})
    check = results.get("check", {})
    paths = {r["path"]: {"samples_per_s": r["samples_per_s"], "cost_vs_line": r["cost_vs_line"]}
             for r in results.get("paths", [])}
    return {
        "path_samples_per_s": paths or None,
        "check_ok": check.get("ok"),  # None until the check has run (intermediate --out files)
        "check_reference": check.get("reference"),
        "check_max_rel_err": check.get("max_rel_err"),
        "check_rtol": CHECK_RTOL,
        "device": dev["device"],
        "platform": dev["platform"],
        "pipeline_f64_samples_per_s": rate(p64),
        "pipeline_f32_samples_per_s": rate(p32),
        "pipeline_K": p64["K"] if p64 else None,
        "grad_f64_samples_per_s": rate(g64),
        "grad_f32_samples_per_s": rate(g32),
        "grad_mode": g64["mode"] if g64 else None,
        "grad_note": results.get("grad_note"),
        "grad_K": g64["K"] if g64 else None,
        "rnea_f64_samples_per_s": rnea64.get("samples_per_s"),
        "rnea_f32_samples_per_s": rnea32.get("samples_per_s"),
        "rnea_fused_f64_samples_per_s": rnea64.get("fused_samples_per_s"),
        "pinocchio_rnea_samples_per_s": pin,
        "pinocchio_rnea_parallel_per_s": pin_par.get("samples_per_s"),
        "pinocchio_rnea_parallel_threads": pin_par.get("threads"),
        "pinocchio_rnea_parallel_1thread_per_s": pin_par.get("threads_1", {}).get("samples_per_s"),
        "pinocchio_rnea_derivatives_per_s": pin_der.get("samples_per_s"),
        "pinocchio_rnea_derivatives_parallel_per_s": pin_der.get("parallel", {}).get("samples_per_s"),
        "mjx_inverse_samples_per_s": mjx_best,
        "reproduce_wall_s": reproduce_s,
        "reproduce_note": reproduce_note,
        "compile_s": p64["compile_s"] if p64 else None,
        "grad_compile_s": g64["compile_s"] if g64 else None,
        "robot_grad_compile_s": (results.get("robot_grad") or {}).get("compile_s"),
        "robot_grad_run_s": (results.get("robot_grad") or {}).get("run_s"),
        "robot_grad_over_forward_rate": (results.get("robot_grad") or {}).get("grad_over_forward_rate"),
        "flops_per_sample_f64": flops.get("float64", {}).get("flops_per_sample"),
        "flops_per_sample_f32": flops.get("float32", {}).get("flops_per_sample"),
        "peak_fraction_f64": frac(p64, "float64"),
        "peak_fraction_f32": frac(p32, "float32"),
        "peak_flops": peak,
        "ratios": {
            "pipeline_f64_over_pinocchio_rnea": ratio(rate(p64), pin),
            "rnea_f64_over_pinocchio_rnea": ratio(rnea64.get("samples_per_s"), pin),
            "rnea_fused_f64_over_pinocchio_rnea": ratio(rnea64.get("fused_samples_per_s"), pin),
            "pipeline_f64_over_pinocchio_rnea_parallel": ratio(rate(p64), pin_par.get("samples_per_s")),
            "rnea_f64_over_pinocchio_rnea_parallel": ratio(rnea64.get("samples_per_s"), pin_par.get("samples_per_s")),
            "rnea_fused_f64_over_pinocchio_rnea_parallel": ratio(rnea64.get("fused_samples_per_s"),
                                                                 pin_par.get("samples_per_s")),
            "grad_f64_over_pinocchio_rnea_derivatives": ratio(rate(g64), pin_der.get("samples_per_s")),
            "pipeline_f64_over_mjx_inverse": ratio(rate(p64), mjx_best),
            "grad_over_pipeline_f64": ratio(rate(g64), rate(p64)),
            "grad_over_pipeline_f32": ratio(rate(g32), rate(p32)),
        },
        "peak_memory": {"max_rss_bytes": max_rss_bytes(), "device_peak_bytes": device_peak_bytes(jax),
                        "pipeline_xla_buffer_bytes_largest_K": p64["xla_buffer_bytes"] if p64 else None},
        "check_tc1_nominal_energy_J": results.get("check", {}).get("energy_J"),
        "load_average_start": load_start,
        "load_average_end": os.getloadavg(),
        "bench_wall_s": time.perf_counter() - t_start,
        "command": " ".join(["python", *sys.argv]),
        "jax_version": jax.__version__,
        "python": platform.python_version(),
    }


def write_atomic(path, text):
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="K in 1, 64; small anchors; no reproduce (< 1 min on 2 cores)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--ks", default=None, help="comma-separated candidate counts (default 1,64,1024,16384)")
    ap.add_argument("--grad-ks", default=None, help="candidate counts of the gradient (default: CPU 64,1024; GPU all)")
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=None, help="candidates per vmapped chunk (default CPU 64, GPU 4096)")
    ap.add_argument("--grad-chunk", type=int, default=None, help="candidates per gradient chunk (CPU 16, GPU 512)")
    ap.add_argument("--grad-modes", default="reverse,forward")
    ap.add_argument("--profile", default="poly5", help="profile family of the candidates")
    ap.add_argument("--no-anchors", action="store_true")
    ap.add_argument("--no-grad", action="store_true")
    ap.add_argument("--reproduce", action="store_true", help="also time `jaxenergy reproduce` (minutes)")
    ap.add_argument("--paths", action="store_true", help="also time the pipeline on each path kind (float64, "
                                                         "the largest K), against the line")
    ap.add_argument("--rnea-batch", type=int, default=None)
    ap.add_argument("--out", default=None, help="also write the JSON object here (rewritten after every step)")
    ap.add_argument("--dump-hlo", default=None, help="write the optimised HLO of the K=64 pipeline into this folder")
    # self-test of the energy check: the kernels' energies are multiplied by 1 + this before
    # the comparison (tests/test_bench_script.py shows that 1e-6 fails the run)
    ap.add_argument("--self-test-perturb", type=float, default=0.0, help=argparse.SUPPRESS)
    args = ap.parse_args()

    t_start = time.perf_counter()
    load_start = os.getloadavg()
    set_cpu_xla_flags()  # none on a jaxlib that does not know them (config.CPU_XLA_FLAGS_JAXLIB)
    enable_x64()
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxenergy.robot import ur5
    try:
        from jaxenergy.taskfile import paper_tc1
    except ImportError:  # an older copy of the package (JAXENERGY_BENCH_ROOT)
        from jaxenergy.task import paper_tc1

    dev = device_info(jax)
    gpu = dev["platform"] != "cpu"
    task = paper_tc1()
    n = task.samples
    ks = [int(x) for x in (args.ks or ("64" if args.quick else "1,64,1024,16384")).split(",")]
    if args.grad_ks:
        grad_ks = [int(x) for x in args.grad_ks.split(",")]
    else:
        # CPU: one size (each gradient compiles apart)
        grad_ks = [k for k in ks if gpu or k == 64] or ks[:1]
    no_grad = args.no_grad
    dtypes = args.dtypes.split(",")
    chunk = args.chunk or (4096 if gpu else 64)
    grad_chunk = args.grad_chunk or (512 if gpu else 16)
    repeats = 3 if args.quick else args.repeats
    budget = 2.0 if args.quick else 10.0
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else (lambda *a: print(*a, flush=True))
    log(f"device: {dev['device']} ({dev['platform']}), jax {jax.__version__}, XLA_FLAGS={os.environ.get('XLA_FLAGS')}")
    log(f"load average at start: {load_start}")

    results = {"pipeline": [], "grad": [], "anchors": {}}
    flops = {}
    robots = {"float64": ur5(), "float32": ur5().astype(np.float32)}
    jdt = {"float64": jnp.float64, "float32": jnp.float32}
    reproduce_s, reproduce_note = None, "skipped (pass --reproduce; scripts/bench_reproduce.py times it alone)"

    def checkpoint():
        if args.out:
            summary = summarize(results, dev, flops, load_start, t_start, jax, reproduce_s, reproduce_note)
            write_atomic(args.out, json.dumps({**summary, "details": results}, indent=1, default=float))

    from jaxenergy.profiles import nominal_params

    p_nominal = np.asarray(nominal_params(task, args.profile))
    kf = 64  # the FLOP count comes from an unchunked compile of this many candidates
    # checked candidates: the nominal one (candidate 0 of every run) and candidate 1 of the
    # random draw (a poly5 profile inside the bounds; run alone through K = 1's kernel)
    check_params = np.stack([p_nominal, random_params(np, task, args.profile, 2, np.float64)[1]])
    check_rows = []
    unchunked = {}

    # --- full pipeline (candidate 0 is the nominal orientation: the correctness check)
    for dt in dtypes:
        for k in ks:
            params = random_params(np, task, args.profile, k, dt)
            params[0] = p_nominal
            params = jnp.asarray(params)
            fn = pipeline_fn(jax, jnp, task, args.profile, jdt[dt], chunk)
            r = timed(jax, fn, (robots[dt], params), repeats, budget)
            r.update(K=k, N=n, dtype=dt, samples_per_s=k * n / r["run_s"], best_samples_per_s=k * n / r["run_min_s"],
                     chunk=min(chunk, k), load=os.getloadavg()[0])
            e0 = float(timed.last_output.energy[0])
            r["nominal_energy_J"] = e0
            check_rows.extend(kernel_check_rows(jax, jnp, np, robots[dt], params, dt, k, check_params))
            if dt == "float64" and "check" not in results:
                results["check"] = {"energy_J": e0, "energy_rel_err": abs(e0 / TC1_NOMINAL_ENERGY - 1.0),
                                    "manipulability_index": float(timed.last_output.manipulability_index[0])}
                log(f"check: tc1 nominal energy {e0:.10f} J (rel. err {results['check']['energy_rel_err']:.1e} vs "
                    f"{TC1_NOMINAL_ENERGY}), manipulability index {results['check']['manipulability_index']:.10f}")
            if k == kf and k <= chunk:
                unchunked[dt] = timed.last_compiled
            results["pipeline"].append(r)
            log(f"pipeline {dt:7s} K={k:6d} x N={n}: {r['samples_per_s']:10.3g} samples/s "
                f"(best {r['best_samples_per_s']:.3g}; run {r['run_s'] * 1e3:.1f} ms, compile {r['compile_s']:.1f} s, "
                f"{r['runs']} runs, load {r['load']:.1f})")
            checkpoint()

    # --- path kinds: the same pipeline on tasks of tc1's duration and sampling. The machine is
    # shared, so every kind is compiled first and then timed round-robin (one run of each per
    # round): the ratio to the line is the median of the per-round ratios.
    if args.paths:
        k = max(ks)
        runs = {}
        for label, ptask in path_tasks(task).items():
            params = random_params(np, ptask, args.profile, k, "float64")
            params[0] = p_nominal
            fn = pipeline_fn(jax, jnp, ptask, args.profile, jnp.float64, chunk)
            args_ = (robots["float64"], jnp.asarray(params))
            t0 = time.perf_counter()
            compiled = jax.jit(fn).lower(*args_).compile()
            compile_s = time.perf_counter() - t0
            out = block(jax, compiled(*args_))  # first run, dropped
            runs[label] = (compiled, args_, ptask.samples, compile_s, float(out.energy[0]))
        rounds = {label: [] for label in runs}
        for _ in range(max(repeats, 3) * 3):
            for label, (compiled, args_, *_rest) in runs.items():
                t0 = time.perf_counter()
                block(jax, compiled(*args_))
                rounds[label].append(time.perf_counter() - t0)
        results["paths"] = []
        line_times = rounds["line"]
        for label, (compiled, args_, n_samples, compile_s, e0) in runs.items():
            times = rounds[label]
            r = dict(path=label, K=k, N=n_samples, run_s=median(times), run_min_s=min(times), runs=len(times),
                     compile_s=compile_s, samples_per_s=k * n_samples / median(times),
                     cost_vs_line=median([a / b for a, b in zip(times, line_times)]),
                     cost_vs_line_best=min(times) / min(line_times), nominal_energy_J=e0, load=os.getloadavg()[0])
            results["paths"].append(r)
            log(f"path {label:17s} K={k} x N={n_samples}: {r['samples_per_s']:10.3g} samples/s, "
                f"{r['cost_vs_line']:.2f}x the line's cost (best/best {r['cost_vs_line_best']:.2f}x; compile "
                f"{compile_s:.1f} s, {len(times)} rounds, load {r['load']:.1f})")
        checkpoint()

    # the independent energy check of every (dtype, K) kernel just timed (fails the run)
    results["check"] = results.get("check", {})
    try:
        results["check"].update(check_energies(jax, jnp, np, robots["float64"], task, args.profile, check_rows,
                                               args.self_test_perturb))
    except Exception as e:  # noqa: BLE001 - a reference that cannot be computed fails the check
        results["check"].update(ok=False, reference=f"failed: {type(e).__name__}: {e}", trajectories=[])
        for row in check_rows:
            row.update(params=[float(x) for x in np.asarray(row["params"]).ravel()], ok=False)
    results["check"]["rows"] = check_rows
    for row in check_rows:
        if "reference_J" in row:
            log(f"check {row['dtype']:7s} K={row['K']:6d} {row['candidate']:8s}: "
                f"kernel {row['energy_checked_J']:.12g} J, reference {row['reference_J']:.12g} J, rel. err {row['rel_err']:.1e} (tol {row['rtol']:.0e}) "
                f"{'ok' if row['ok'] else 'FAILED'}")
    for i, tr in enumerate(results["check"]["trajectories"]):
        log(f"check trajectory {i}: {tr}")
    log(f"check: {'ok' if results['check']['ok'] else 'FAILED'} (reference: {results['check']['reference']})")
    checkpoint()

    # FLOPs of one sample: the unchunked compile (a chunked lax.map counts its body once)
    for dt in dtypes:
        compiled = unchunked.get(dt)
        if compiled is None:
            params = jnp.asarray(random_params(np, task, args.profile, kf, dt))
            fn = pipeline_fn(jax, jnp, task, args.profile, jdt[dt], kf)
            compiled = jax.jit(fn).lower(robots[dt], params).compile()
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, (list, tuple)) else cost
        text = compiled.as_text()
        flops[dt] = {"flops_per_sample": cost.get("flops", float("nan")) / (kf * n),
                     "transcendentals_per_sample": cost.get("transcendentals", float("nan")) / (kf * n),
                     "bytes_accessed_per_sample": cost.get("bytes accessed", float("nan")) / (kf * n),
                     "fusions": text.count(" fusion(")}
        if args.dump_hlo:
            os.makedirs(args.dump_hlo, exist_ok=True)
            write_atomic(os.path.join(args.dump_hlo, f"pipeline_{dt}_K{kf}.hlo.txt"), text)
        log(f"flops {dt}: {flops[dt]}")
    checkpoint()

    # --- anchors
    if not args.no_anchors:
        if gpu:
            results["anchors"]["pinocchio"] = {"skipped": "CPU anchor (per-sample Python loop): see the CPU table"}
        else:
            results["anchors"]["pinocchio"] = pinocchio_anchor(
                np, robots["float64"], 5000 if args.quick else 20000, n_batch=20000 if args.quick else 200000,
                n_deriv=2000 if args.quick else 20000)
        pr = results["anchors"]["pinocchio"]
        log(f"pinocchio rnea loop: {pr.get('samples_per_s', pr.get('skipped'))}")
        if "parallel" in pr:
            par = {k: v for k, v in pr["parallel"].items() if k.startswith("threads_")}
            log(f"pinocchio rneaInParallel: {pr['parallel'].get('samples_per_s', pr['parallel'].get('note'))} "
                f"(best of {par})")
            log(f"pinocchio computeRNEADerivatives loop: {pr['derivatives']['samples_per_s']:.3g} samples/s; "
                f"parallel: {pr['derivatives']['parallel']}")
        mjx_b = 4096 if args.quick else (262144 if gpu else 20000)
        results["anchors"]["mjx"] = {}
        for dt in (dtypes if gpu else ["float64"]):
            r = mjx_anchor(jax, jnp, np, robots[dt], mjx_b, getattr(np, dt), repeats)
            results["anchors"]["mjx"][dt] = r
            log(f"mjx.inverse {dt}: {r.get('samples_per_s', r.get('skipped'))}")
            checkpoint()
        rb = args.rnea_batch or (1 << 16 if args.quick else (1 << 24 if gpu else 1 << 20))
        results["anchors"]["rnea"] = {}
        for dt in (["float64"] if args.quick else dtypes):
            r = rnea_anchor(jax, jnp, np, robots[dt], rb, dt, repeats)
            results["anchors"]["rnea"][dt] = r
            log(f"rnea {dt}: {r['samples_per_s']:.3g} samples/s as (B, 6) torques, "
                f"{r['fused_samples_per_s']:.3g} consumed in-kernel (batch {rb}, {r['flops_per_sample']:.0f} FLOP/sample)")
            checkpoint()

    # --- gradient of the smoothed energy: every Robot leaf (one candidate), then the profile parameters
    if not args.no_grad:
        rg = robot_grad_anchor(jax, jnp, np, robots["float64"], task, "linear", repeats, budget)
        results["robot_grad"] = rg
        log(f"robot grad f64 ({rg['scalars']} scalars, N={rg['N']}): compile {rg['compile_s']:.1f} s "
            f"(forward {rg['forward_compile_s']:.1f} s), run {rg['run_s'] * 1e3:.2f} ms "
            f"(forward {rg['forward_run_s'] * 1e3:.2f} ms, ratio {rg['grad_over_forward_rate']:.2f})")
        checkpoint()
    if no_grad:
        results["grad_note"] = "skipped (--no-grad)"
    else:
        for mode in (["reverse"] if args.quick and args.grad_modes == "reverse,forward" else args.grad_modes.split(",")):
            for dt in dtypes:
                for k in grad_ks:
                    c = min(grad_chunk, k)
                    if k % c:
                        continue
                    params = jnp.asarray(random_params(np, task, args.profile, k, dt))
                    fn = grad_fn(jax, jnp, task, args.profile, jdt[dt], c, mode)
                    r = timed(jax, fn, (robots[dt], params), repeats, budget)
                    r.update(K=k, N=n, dtype=dt, mode=mode, samples_per_s=k * n / r["run_s"], chunk=c,
                             load=os.getloadavg()[0])
                    results["grad"].append(r)
                    log(f"grad {mode:7s} {dt:7s} K={k:6d}: {r['samples_per_s']:10.3g} samples/s "
                        f"(run {r['run_s'] * 1e3:.1f} ms, compile {r['compile_s']:.1f} s, load {r['load']:.1f})")
                    checkpoint()

    if args.reproduce and not args.quick:
        reproduce_s, reproduce_note = reproduce_anchor()

    summary = summarize(results, dev, flops, load_start, t_start, jax, reproduce_s, reproduce_note)
    checkpoint()
    if args.json:
        print(json.dumps({**summary, "details": results}, indent=1, default=float))
    else:
        log("\nsummary:")
        for key, value in summary.items():
            log(f"  {key}: {value}")
    if not summary["check_ok"]:
        log("ENERGY CHECK FAILED: a benchmarked kernel disagrees with the independent reference "
            "(details.check.rows); its rates are not valid")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
