"""Probe: does rematerialising each sample (``jax.checkpoint`` inside ``map_samples``) speed the
reverse-mode gradient of the smoothed energy (profile parameters, K candidates)?

Usage: ``python scripts/probe_remat.py [--ks 1024,16384] [--dtypes float64,float32]``; prints
one JSON line per (mode, dtype, K): samples/s, compile seconds, and the gradient's largest
difference from the plain mode's. Modes: ``plain`` (the library), ``remat`` (every sample's
forward recomputed in the backward pass instead of its residuals stored). A probe, not a
library option: BENCHMARKS.md records what it measured.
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

import bench
import jaxenergy.metrics as E
import jaxenergy.pipeline as P
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1

PLAIN = P.map_samples


def remat_map_samples(fn, args, t):
    return PLAIN(jax.checkpoint(fn), args, t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ks", default="1024,16384")
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--chunk", type=int, default=None)
    a = ap.parse_args()
    gpu = jax.devices()[0].platform != "cpu"
    chunk = a.chunk or (512 if gpu else 16)
    task, robot = paper_tc1(), ur5()
    for dt in a.dtypes.split(","):
        dtype = getattr(jnp, dt)
        r = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else x, robot)
        for k in map(int, a.ks.split(",")):
            ps = jnp.asarray(bench.random_params(np, task, "poly5", k, np.dtype(dt)))
            ref = None
            for mode in ("plain", "remat"):
                E.map_samples = PLAIN if mode == "plain" else remat_map_samples
                run = bench.grad_fn(jax, jnp, task, "poly5", dtype, chunk, "reverse")
                t0 = time.perf_counter()
                c = jax.jit(run).lower(r, ps).compile()
                comp = time.perf_counter() - t0
                out = jax.block_until_ready(c(r, ps))
                best = np.inf
                for _ in range(5):
                    t0 = time.perf_counter()
                    jax.block_until_ready(c(r, ps))
                    best = min(best, time.perf_counter() - t0)
                g = np.asarray(out[1], dtype=float)
                ref = g if ref is None else ref
                print(json.dumps({"mode": mode, "dtype": dt, "K": k, "samples_per_s": k * task.samples / best,
                                  "run_s": best, "compile_s": comp, "max_abs_diff_vs_plain": float(np.max(np.abs(g - ref))),
                                  "device": str(jax.devices()[0]), "load": os.getloadavg()[0]}), flush=True)
    E.map_samples = PLAIN


if __name__ == "__main__":
    main()
