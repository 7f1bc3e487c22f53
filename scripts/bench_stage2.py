"""Stage 2 of the optimiser by autodiff against finite differences: the paper's study end to end.

Runs ``jaxenergy.paper.reproduce`` (all 20 optimisations plus the baselines, no figures, no
MuJoCo verification) once per gradient mode, each in a fresh process with an empty persistent
compilation cache, and prints one JSON object: the wall time per mode (compilation included),
and the largest relative difference of the 24 rows' energies and of each row's own objective
between the modes (the optima must agree: the descent differs only in its gradient), and each
mode's rows (``rows_by_mode``), so that runs of one mode each can be compared later.

Usage: python scripts/bench_stage2.py [--modes fd,autodiff] [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
from jaxenergy.results import atomic_write  # noqa: E402

CHILD = r"""
import json, sys, time
sys.path.insert(0, {root!r})
from jaxenergy.config import enable_x64, set_cpu_xla_flags
set_cpu_xla_flags(); enable_x64()
import jax
from jaxenergy.optimizer import OptimizerOptions
from jaxenergy.paper import reproduce
t0 = time.perf_counter()
res = reproduce(out={out!r}, opt=OptimizerOptions(gradient={mode!r}), figures=False, verify=None)
wall = time.perf_counter() - t0
rows = [dict(case=r["test_case"], objective=r["objective"], profile=r["profile"], energy=r["energy_J"],
             objective_value=r["energy_J"] if r["objective"] == "energy" else r["inverse_manipulability_s"])
        for r in res["rows"]]
print("RESULT " + json.dumps(dict(wall_s=wall, device=str(jax.devices()[0].device_kind), rows=rows)))
"""


def run(mode: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, JAXENERGY_CACHE_DIR=os.path.join(tmp, "cache"))
        code = CHILD.format(root=ROOT, out=os.path.join(tmp, "out"), mode=mode)
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"mode {mode}: the child failed:\n{p.stderr[-4000:]}")
        line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
        out = json.loads(line[len("RESULT "):])
        out["process_wall_s"] = time.perf_counter() - t0
        return out


def rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", default="fd,autodiff")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    modes = a.modes.split(",")
    res = {m: run(m) for m in modes}
    out = {"modes": modes, "device": res[modes[0]]["device"],
           "wall_s": {m: res[m]["wall_s"] for m in modes},
           "process_wall_s": {m: res[m]["process_wall_s"] for m in modes},
           "load_average": os.getloadavg(),
           "rows_by_mode": {m: res[m]["rows"] for m in modes}}
    if len(modes) > 1:
        base = {(r["case"], r["objective"], r["profile"]): r for r in res[modes[0]]["rows"]}
        de, do = 0.0, 0.0
        for r in res[modes[1]]["rows"]:
            b = base[(r["case"], r["objective"], r["profile"])]
            if r["energy"] is not None and b["energy"] is not None:
                de = max(de, rel(r["energy"], b["energy"]))
            if r.get("objective_value") is not None and b.get("objective_value") is not None:
                do = max(do, rel(r["objective_value"], b["objective_value"]))
        out["max_rel_energy_diff"] = de
        out["max_rel_objective_diff"] = do
        out["rows"] = len(base)
    text = json.dumps(out, indent=1)
    print(text)
    if a.out:
        atomic_write(a.out, text)


if __name__ == "__main__":
    main()
