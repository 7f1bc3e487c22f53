"""Wall time and peak memory of the README's Python example, as a user runs it.

Extracts the first ```python block under "## Python" of README.md, runs it with ``python`` in a
fresh process with an empty persistent compilation cache (``/usr/bin/time -v`` for the peak
resident memory where it exists), and prints one JSON object: ``wall_s``, ``max_rss_gb``, the
example's printed lines, and the load average. The example calls ``je.set_cpu_xla_flags()``
itself; ``JAXENERGY_NO_CPU_FLAGS=1`` in the environment runs it without the flag (the output's
``cpu_flag_opt_out``). ``--repeat N`` runs it N times and adds the median.

``--phases`` instead times the example's stages in this process (import, the nominal
evaluation, tracing and compiling the full-robot gradient, running it) and, beside them, the
compile of ``jax.grad`` of the same energy with respect to the 4 profile parameters and to the 6
masses alone (empty compilation cache; the CPU flag only with ``--with-cpu-flag``).
``--compiler-options JSON`` (with ``--phases``) compiles the full-robot gradient alone with those
XLA options (``lower(...).compile(compiler_options=...)``); ``compile_cpu_s`` is the compile's
CPU time (the machine's load moves it less than the wall time); ``rerun_s`` is the mean of 5
calls; ``hlo_instructions`` and ``fusions`` count the optimised HLO (figures load does not move).

Usage: python scripts/time_readme_example.py [--repeat N] [--phases [--with-cpu-flag] [--compiler-options JSON]]
"""
import argparse, json, os, re, shutil, subprocess, sys, tempfile, time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def example() -> str:
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    part = text.split("## Python", 1)[1]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


PHASES = r"""
import json, re, time, dataclasses
OPTS = json.loads({opts!r})
T0 = time.perf_counter()
import jax, jax.numpy as jnp
import jaxenergy as je
{flag}
je.enable_x64()
robot, task = je.ur5(), je.paper_tc1()
out = {{"import_s": time.perf_counter() - T0}}
t = time.perf_counter(); m = je.evaluate(task); float(m.energy)
out["evaluate_s"] = time.perf_counter() - t
params = jnp.asarray(je.nominal_params(task, "linear"))
smooth = je.EnergyOptions().smooth(temperature=0.5)
E = lambda r, p: je.candidate_energy(r, task, je.orientation(task, "linear", p), smooth)
for name, f, args in (("all_robot", jax.grad(E), (robot, params)),
                      ("profile_params", jax.grad(E, argnums=1), (robot, params)),
                      ("masses", jax.grad(lambda m, p: E(dataclasses.replace(robot, mass=m), p)), (robot.mass, params))):
    t = time.perf_counter(); lo = jax.jit(f).lower(*args); t1 = time.perf_counter(); p1 = time.process_time()
    c = lo.compile(compiler_options=OPTS) if OPTS else lo.compile()
    t2 = time.perf_counter(); p2 = time.process_time(); jax.block_until_ready(c(*args)); t3 = time.perf_counter()
    for _ in range(5):
        jax.block_until_ready(c(*args))
    text = c.as_text()
    out[name] = {{"trace_s": t1 - t, "compile_s": t2 - t1, "compile_cpu_s": p2 - p1, "run_s": t3 - t2, "rerun_s": (time.perf_counter() - t3) / 5,
                 "hlo_instructions": len(re.findall(r"\n\s+(?:ROOT )?%\S+ = ", text)), "fusions": text.count(" fusion(")}}
    if {only_robot}:
        break
print("PHASES " + json.dumps(out))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--with-cpu-flag", action="store_true", help="with --phases: call je.set_cpu_xla_flags() first")
    ap.add_argument("--repeat", type=int, default=1, help="run the example this many times; adds the median")
    ap.add_argument("--phases", action="store_true")
    ap.add_argument("--compiler-options", default=None,
                    help="with --phases: a JSON dict of XLA options for the full-robot gradient's compile alone")
    a = ap.parse_args()
    if a.phases:
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, JAXENERGY_CACHE_DIR=os.path.join(tmp, "cache"), PYTHONPATH=ROOT)
            flag = "je.set_cpu_xla_flags()" if a.with_cpu_flag else ""
            code = PHASES.format(flag=flag, opts=a.compiler_options or "{}", only_robot=bool(a.compiler_options))
            p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, cwd=tmp)
        if p.returncode != 0:
            raise SystemExit(p.stderr[-4000:])
        line = [x for x in p.stdout.splitlines() if x.startswith("PHASES ")][-1]
        res = json.loads(line[len("PHASES "):])
        res.update(with_cpu_flag=a.with_cpu_flag, compiler_options=a.compiler_options, cpu_flag_opt_out=bool(os.environ.get("JAXENERGY_NO_CPU_FLAGS")),
                   load_average=os.getloadavg())
        print(json.dumps(res, indent=1))
        return
    if a.repeat < 1:
        raise SystemExit(f"--repeat {a.repeat}: expected a positive integer")
    runs = [run_example(example()) for _ in range(a.repeat)]
    walls = sorted(r["wall_s"] for r in runs)
    print(json.dumps({"runs": runs, "median_wall_s": walls[len(walls) // 2],
                      "cpu_flag_opt_out": bool(os.environ.get("JAXENERGY_NO_CPU_FLAGS"))}, indent=1))


def run_example(code: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "example.py")
        with open(path, "w") as fh:
            fh.write(code)
        env = dict(os.environ, JAXENERGY_CACHE_DIR=os.path.join(tmp, "cache"), PYTHONPATH=ROOT)
        timer = ["/usr/bin/time", "-v"] if shutil.which("/usr/bin/time") else []
        t0 = time.perf_counter()
        p = subprocess.run(timer + [sys.executable, path], env=env, capture_output=True, text=True, cwd=tmp)
        wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(p.stderr[-4000:])
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    return {"wall_s": wall, "max_rss_gb": int(rss.group(1)) / 1e6 if rss else None,
            "printed": p.stdout.strip().splitlines(), "load_average": os.getloadavg()}


if __name__ == "__main__":
    main()
