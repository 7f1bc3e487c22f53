"""Compile time of the optimiser's kernels for test cases 1 and 2 (poly5, energy), fresh process.

Usage: ROOT=<a checkout's root> python scripts/bench_optimizer_compile.py  (prints one JSON line:
wall time, ``compile_stats()``, every XLA compilation counted by ``jax.monitoring`` (the
eager operations' too) and the two optimal energies). ROOT may be an older copy of the
package, for before/after figures in one session (BENCHMARKS.md).
"""
import json, os, sys, time
sys.path.insert(0, os.environ["ROOT"])
from jaxenergy.config import enable_x64, set_cpu_xla_flags
set_cpu_xla_flags(); enable_x64()
import jax
XLA = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: XLA.append(secs) if event == "/jax/core/compile/backend_compile_duration" else None)
from jaxenergy import optimizer as O
try:
    from jaxenergy.taskfile import paper_tc1, paper_tc2
except ImportError:
    from jaxenergy.task import paper_tc1, paper_tc2
t0 = time.time()
r = O.optimize_many([(paper_tc1(), "poly5", "energy"), (paper_tc2(), "poly5", "energy")])
print(json.dumps({"root": os.environ["ROOT"], "wall": time.time() - t0, "compile": O.compile_stats(), "xla_compiles": len(XLA), "xla_compile_s": sum(XLA), "E": [x.energy for x in r]}))
