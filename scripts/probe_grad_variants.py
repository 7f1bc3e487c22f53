"""Probe: which formulation of the reverse-mode gradient is fastest on this device?

Usage: ``python scripts/probe_grad_variants.py [--k 16384] [--chunk C] [--dtypes float64,float32]
[--variants fwd,rev,...] [--deadline 480] [--out FILE]``. Prints one JSON line per (variant,
dtype): samples/s, compile seconds, XLA's FLOP and byte estimates per sample, and the
gradient's largest relative difference from ``rev`` (the library's plain ``jax.grad``). The
workload is bench.py's: test case 1 (N = 751), K poly5 candidates, smoothed energy, gradient
with respect to the profile parameters, chunks of C candidates under ``lax.map``.

Variants:
  fwd         the forward pass alone (the reference rate)
  rev         ``jax.grad`` of the library's pipeline (stage boundaries stored by ``A.keep``)
  rev_nokeep  the same with ``A.keep`` the plain identity
  adj         RNEA's derivative by the hand-written adjoint (jaxenergy.adjoint, custom_vjp)
  adj_nokeep  both
  psg         per-sample ``value_and_grad`` under vmap, reduced by one variadic reduce
  psg_adj     psg with the adjoint
  jacfwd      forward mode (one tangent per parameter)
  fd          one-sided finite differences (P + 1 forward passes; the optimiser's stencil)

A probe, not a library option: BENCHMARKS.md records what it measured.
"""
import argparse, json, os, sys, time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from jaxenergy.config import enable_x64, set_cpu_xla_flags

set_cpu_xla_flags()
enable_x64()
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

import bench
import jaxenergy._algebra as A
import jaxenergy.pipeline as PL
from jaxenergy.adjoint import rnea_cs_adjoint
from jaxenergy.dynamics import rnea_cs
from jaxenergy.electrical import EnergyOptions
from jaxenergy.metrics import candidate_energy
from jaxenergy.grid import time_grid, trapezoid_weights
from jaxenergy.profiles import orientation
from jaxenergy.results import atomic_write
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1
from jaxenergy.trajectory import select_branch

KEEP = A._keep
SMOOTH = EnergyOptions().smooth(temperature=0.5, sign_eps=0.05)


def setup(variant):
    A._keep = (lambda x: x) if "nokeep" in variant else KEEP
    PL.rnea_cs = rnea_cs_adjoint if "adj" in variant else rnea_cs


def per_sample_grad(robot, task, dtype):
    t = time_grid(task, dtype)
    w = trapezoid_weights(t.shape[0], t.dtype) * task.step

    def one(p):
        b = select_branch(robot, task, orientation(task, "poly5", p), t[0])

        def f(pp, ti):
            return PL.sample(robot, task, orientation(task, "poly5", pp), b, ti, SMOOTH).drawn

        v, g = jax.vmap(lambda ti: jax.value_and_grad(f)(p, ti))(t)
        cols = (w * v,) + tuple(w * g[:, j] for j in range(g.shape[1]))
        z = jnp.zeros((), v.dtype)
        out = lax.reduce(cols, tuple(z for _ in cols), lambda a, b: tuple(x + y for x, y in zip(a, b)), (0,))
        return out[0], jnp.stack(out[1:])

    return one


def make(variant, robot, task, dtype, chunk):
    energy = lambda p: candidate_energy(robot, task, orientation(task, "poly5", p), SMOOTH, dtype=dtype)  # noqa: E731
    if variant == "fwd":
        one_chunk = lambda ps: (jax.vmap(energy)(ps), jnp.zeros_like(ps))  # noqa: E731
    elif variant.startswith("psg"):
        one_chunk = jax.vmap(per_sample_grad(robot, task, dtype))
    elif variant == "jacfwd":
        one_chunk = lambda ps: (jax.vmap(energy)(ps), jax.vmap(jax.jacfwd(energy))(ps))  # noqa: E731
    elif variant == "fd":
        def one_chunk(ps):
            e0 = jax.vmap(energy)(ps)
            h = jnp.asarray(1e-6 if dtype == jnp.float64 else 1e-3, ps.dtype)
            eye = jnp.eye(ps.shape[1], dtype=ps.dtype)
            return e0, jnp.stack([(jax.vmap(energy)(ps + h * eye[j]) - e0) / h for j in range(ps.shape[1])], -1)
    else:
        def one_chunk(ps):
            def total(x):
                e = jax.vmap(energy)(x)
                return jnp.sum(e), e
            (_, e), g = jax.value_and_grad(total, has_aux=True)(ps)
            return e, g

    def run(ps):
        k, p = ps.shape
        if k <= chunk:
            return one_chunk(ps)
        e, g = lax.map(one_chunk, ps.reshape(k // chunk, chunk, p))
        return e.reshape(k), g.reshape(k, p)

    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", type=int, default=16384)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--variants", default="fwd,rev,adj,psg_adj,rev_nokeep,adj_nokeep,psg,fd,jacfwd")
    ap.add_argument("--deadline", type=float, default=480.0, help="start no new compile after this many seconds")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    start = time.perf_counter()
    gpu = jax.devices()[0].platform != "cpu"
    chunk = a.chunk or (512 if gpu else 16)
    task, robot = paper_tc1(), ur5()
    rows = []
    for dt in a.dtypes.split(","):
        dtype = getattr(jnp, dt)
        r = jax.tree_util.tree_map(
            lambda x: jnp.asarray(x, dtype) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else x, robot)
        ps = jnp.asarray(bench.random_params(np, task, "poly5", a.k, np.dtype(dt)))
        ref = None
        for variant in a.variants.split(","):
            if time.perf_counter() - start > a.deadline:
                print(json.dumps({"variant": variant, "dtype": dt, "skipped": "deadline"}), flush=True)
                continue
            setup(variant)
            fn = make(variant, r, task, dtype, chunk)
            res = bench.timed(jax, fn, (ps,), 5, 6.0)
            e, g = bench.timed.last_output
            row = {"variant": variant, "dtype": dt, "K": a.k, "N": task.samples, "chunk": chunk,
                   "device": str(jax.devices()[0].device_kind), "samples_per_s": a.k * task.samples / res["run_s"],
                   "run_s": res["run_s"], "compile_s": res["compile_s"],
                   "flops_per_sample": res["flops"] / (min(chunk, a.k) * task.samples),
                   "xla_buffer_bytes": res["xla_buffer_bytes"]}
            if variant == "rev":
                ref = np.asarray(g)
            if ref is not None and variant != "fwd":
                row["max_rel_diff_vs_rev"] = float(np.max(np.abs(np.asarray(g) - ref)) / np.max(np.abs(ref)))
            rows.append(row)
            print(json.dumps(row), flush=True)
            if a.out:
                atomic_write(a.out, json.dumps(rows, indent=1))
    setup("rev")


if __name__ == "__main__":
    main()
