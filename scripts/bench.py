"""Throughput of the jaxenergy pipeline, with its anchors measured in the same run.

Times, for K candidates x N samples (K in 1, 64, 1024, 16384; N = 751 of test-case 1):

* ``pipeline``: the full per-sample pipeline of :func:`jaxenergy.evaluate.evaluate`
  (profile -> tool pose -> IK -> qd, qdd -> RNEA -> drive -> power -> energy, plus the
  manipulability figures), float64 and float32, candidates in chunks (``lax.map``) so that
  any K runs in bounded memory;
* ``grad``: ``jax.value_and_grad`` of the smoothed energy
  (:func:`jaxenergy.evaluate.candidate_energy`) with respect to every candidate's profile
  parameters, reverse mode (what ``jax.grad`` gives a user) and forward mode (``jacfwd``);
* anchors: Pinocchio ``pin.rnea`` called per sample from a Python loop (what a Python user
  does today; CPU only), MJX ``mjx.inverse`` batched with ``vmap``, and our
  :func:`jaxenergy.dynamics.rnea` alone under ``vmap`` (a (B, 6) torque array out).

Every timing: compile separate from run (``jit(...).lower(...).compile()``), the output
blocked on, the first run dropped, the median (and min) of the rest. Also: the device kind,
XLA's FLOP count of one sample (cost analysis of the compiled pipeline) and the fraction of
the device's peak it reaches, peak memory, the load average (the 2-core CPU is shared),
and the wall time of ``jaxenergy reproduce`` (20 optimisations, compile included).

Usage:
  python scripts/bench.py [--quick] [--json] [--ks 1,64,1024,16384] [--dtypes float64,float32]
                          [--repeats 5] [--chunk C] [--grad-chunk C] [--no-anchors] [--no-grad]
                          [--reproduce]

``--quick`` (about a minute on the quiet 2-core CPU): K = 64, float64 and float32, small anchor
batches, no gradient (it compiles for 1-2 minutes on that CPU), no reproduce. ``--json`` prints one JSON object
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
import tempfile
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
    from jaxenergy.evaluate import evaluate
    from jaxenergy.profiles import orientation

    def run(robot, params):
        return chunked(jax, lambda p: evaluate(robot, task, orientation(task, kind, p), dtype=dtype), params, chunk)

    return run


def grad_fn(jax, jnp, task, kind, dtype, chunk, mode):
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.evaluate import candidate_energy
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


# ----------------------------------------------------------------------------- anchors


def pinocchio_anchor(np, robot, n):
    """pin.rnea called once per sample from Python, on the same UR5 model (tests/references.py)."""
    try:
        import pinocchio as pin  # noqa: F401

        spec = importlib.util.spec_from_file_location("references", os.path.join(ROOT, "tests", "references.py"))
        ref = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(ref)
    except Exception as e:  # noqa: BLE001
        return {"skipped": f"Pinocchio not available ({type(e).__name__}: {e})"}
    import pinocchio as pin

    model = ref.pin_model(robot)
    data = model.createData()
    q, qd, qdd = random_states(np, n, np.float64)
    # one contiguous (6,) array per sample, made before timing (rows of the (n, 6) arrays
    # as views measured 15-25 % slower): the anchor is the fastest per-sample Python loop
    ql, qdl, qddl = ([np.ascontiguousarray(x) for x in arr] for arr in (q, qd, qdd))
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for a, b, c in zip(ql, qdl, qddl):
            pin.rnea(model, data, a, b, c)
        runs.append(time.perf_counter() - t0)
    t = median(runs[1:])
    tau_pin = np.array(pin.rnea(model, data, q[0], qd[0], qdd[0]))
    return {"samples": n, "run_s": t, "samples_per_s": n / t, "pin_version": pin.__version__,
            "tau0": tau_pin.tolist()}


def mjx_anchor(jax, jnp, np, robot, b, dtype, repeats):
    """mjx.inverse under jit(vmap) on the MJCF export of the same arm (no drive terms)."""
    try:
        from jaxenergy import mjx_verify
        from jaxenergy.mjcf import mj_model

        model = mj_model(robot, armature=False, damping=False)
        mx = mjx_verify.mjx_model(model, dtype)
        dx = mjx_verify.make_data(mx)
        mjx = mjx_verify._mjx()
    except Exception as e:  # noqa: BLE001
        return {"skipped": f"MJX not available ({type(e).__name__}: {e})"}
    q, qd, qdd = (jnp.asarray(x) for x in random_states(np, b, dtype))

    def run(mx, dx, q, qd, qdd):
        return jax.vmap(lambda a, c, e: mjx.inverse(mx, dx.replace(qpos=a, qvel=c, qacc=e)).qfrc_inverse)(q, qd, qdd)

    with mjx_verify._mjx_config():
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
        import jaxenergy.reproduce  # noqa: F401
    except Exception as e:  # noqa: BLE001
        return None, f"jaxenergy.reproduce not importable ({e})"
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
    return {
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
        "mjx_inverse_samples_per_s": mjx_best,
        "reproduce_wall_s": reproduce_s,
        "reproduce_note": reproduce_note,
        "compile_s": p64["compile_s"] if p64 else None,
        "grad_compile_s": g64["compile_s"] if g64 else None,
        "flops_per_sample_f64": flops.get("float64", {}).get("flops_per_sample"),
        "flops_per_sample_f32": flops.get("float32", {}).get("flops_per_sample"),
        "peak_fraction_f64": frac(p64, "float64"),
        "peak_fraction_f32": frac(p32, "float32"),
        "peak_flops": peak,
        "ratios": {
            "pipeline_f64_over_pinocchio_rnea": ratio(rate(p64), pin),
            "rnea_f64_over_pinocchio_rnea": ratio(rnea64.get("samples_per_s"), pin),
            "rnea_fused_f64_over_pinocchio_rnea": ratio(rnea64.get("fused_samples_per_s"), pin),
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
    ap.add_argument("--rnea-batch", type=int, default=None)
    ap.add_argument("--out", default=None, help="also write the JSON object here (rewritten after every step)")
    ap.add_argument("--dump-hlo", default=None, help="write the optimised HLO of the K=64 pipeline into this folder")
    args = ap.parse_args()

    t_start = time.perf_counter()
    load_start = os.getloadavg()
    set_cpu_xla_flags()  # none on a jaxlib that does not know them (config.CPU_XLA_FLAGS_JAXLIB)
    enable_x64()
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxenergy.robot import ur5
    from jaxenergy.task import paper_tc1

    dev = device_info(jax)
    gpu = dev["platform"] != "cpu"
    task = paper_tc1()
    n = task.samples
    ks = [int(x) for x in (args.ks or ("64" if args.quick else "1,64,1024,16384")).split(",")]
    if args.grad_ks:
        grad_ks = [int(x) for x in args.grad_ks.split(",")]
    else:
        # CPU: each gradient compiles for 1-2 minutes there, so one size (docs/performance.md)
        grad_ks = [k for k in ks if gpu or k == 64] or ks[:1]
    no_grad = args.no_grad or args.quick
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
            results["anchors"]["pinocchio"] = pinocchio_anchor(np, robots["float64"], 5000 if args.quick else 20000)
        pr = results["anchors"]["pinocchio"]
        log(f"pinocchio rnea loop: {pr.get('samples_per_s', pr.get('skipped'))}")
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

    # --- gradient of the smoothed energy
    if no_grad:
        results["grad_note"] = ("skipped in --quick: the gradient compiles for 1-2 min on the 2-core CPU"
                                if args.quick else "skipped (--no-grad)")
    else:
        for mode in args.grad_modes.split(","):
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
