"""The program cache (jaxenergy.programs): exported programs reload bit for bit, bad entries
are rebuilt, keys separate shapes; the compile counter counts XLA compilations."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import programs


def _fn(args):
    x, (w, n) = args
    return {"y": jnp.sin(x) * w, "s": (jnp.sum(x * n), x.shape[0])}


def _fn2(x, w):
    return jnp.sin(x) * w + jnp.cos(x) ** 2


def test_exported_program_reloads_equal(tmp_path):
    x, w = np.linspace(0, 1, 7), np.float64(0.3)
    call, loaded = programs.load_or_export("f", _fn2, (x, w), str(tmp_path))
    assert not loaded
    [entry] = os.listdir(tmp_path)
    assert entry.endswith(".prog")
    again, loaded = programs.load_or_export("f", _fn2, (x, w), str(tmp_path))
    assert loaded
    ref = np.sin(x) * w + np.cos(x) ** 2
    np.testing.assert_array_equal(np.asarray(again(x, w)), np.asarray(call(x, w)))
    np.testing.assert_allclose(np.asarray(again(x, w)), ref, rtol=1e-15, atol=1e-15)
    # other shape, other name, other static settings: other entries
    programs.load_or_export("f", _fn2, (np.zeros(8), w), str(tmp_path))
    programs.load_or_export("g", _fn2, (x, w), str(tmp_path))
    programs.load_or_export("f", _fn2, (x, w), str(tmp_path), static=("smooth", 0.5))
    assert len(os.listdir(tmp_path)) == 4


def test_output_pytree_is_restored(tmp_path):
    args = ((np.arange(3.0), (np.float64(2.0), np.float64(1.5))),)
    programs.load_or_export("tree", _fn, args, str(tmp_path))
    call, loaded = programs.load_or_export("tree", _fn, args, str(tmp_path))
    out = call(*args)
    assert loaded and set(out) == {"y", "s"}
    np.testing.assert_array_equal(np.asarray(out["y"]), np.sin(np.arange(3.0)) * 2.0)
    assert float(out["s"][0]) == 4.5 and int(out["s"][1]) == 3


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_corrupt_entry_is_rebuilt(tmp_path, damage):
    x, w = np.linspace(0, 1, 5), np.float64(0.7)
    programs.load_or_export("f", _fn2, (x, w), str(tmp_path))
    [name] = os.listdir(tmp_path)
    path = tmp_path / name
    data = path.read_bytes()
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data = data[:-10] + bytes([data[-10] ^ 0xFF]) + data[-9:]
    elif damage == "garbage":
        data = b"not a program"
    else:
        data = b""
    path.write_bytes(data)
    call, loaded = programs.load_or_export("f", _fn2, (x, w), str(tmp_path))
    assert not loaded  # rebuilt, never trusted
    np.testing.assert_allclose(np.asarray(call(x, w)), np.sin(x) * w + np.cos(x) ** 2, rtol=1e-15)
    assert programs.load_or_export("f", _fn2, (x, w), str(tmp_path))[1]  # and written again


def test_no_cache_dir_is_plain_jit():
    call, loaded = programs.load_or_export("f", _fn2, (np.ones(3), np.float64(1.0)), None)
    assert not loaded and float(call(np.ones(3), np.float64(1.0))[0]) == pytest.approx(np.sin(1) + np.cos(1) ** 2)


def test_compile_counter_counts_compilations():
    f = jax.jit(lambda x: x * 3.0 + 1.0)
    with programs.CompileCounter() as c:
        f(np.ones(11))
        f(np.ones(11))        # cached in memory: no compile
        f(np.ones(12))        # another shape: one more
    assert c.programs == 2
    assert c.seconds["compile"] > 0 and c.seconds["trace"] > 0
    with programs.CompileCounter() as d:
        f(np.ones(11))
    assert d.programs == 0


def test_engine_kernels_from_the_program_cache_equal_the_traced_ones(tmp_path, monkeypatch):
    """The engine's forward kernel through the program cache (written, then read back in a
    'later process': the in-memory executables forgotten) gives the figures of the plain
    traced kernel bit for bit; a corrupt entry is rebuilt."""
    import jaxenergy as je
    from jaxenergy import batch
    from jaxenergy import profiles as prof

    task = je.paper_tc1()
    ev = batch.Evaluator(je.ur5(), task, je.EnergyOptions(), je.EnergyOptions().smooth(0.5, 0.05), 4, 16)
    lo, hi = (np.asarray(b) for b in prof.param_bounds(task, "linear"))
    X = np.stack([prof.pad_params(task, "linear", lo + f * (hi - lo)) for f in (0.1, 0.5, 0.9)])
    fam = np.full(3, prof.family_index("linear"))

    def figures():
        batch.clear_compiled()
        return ev.screen(fam, X)

    monkeypatch.setattr(programs, "_DIR", None)
    plain = figures()
    folder = tmp_path / "programs"
    monkeypatch.setattr(programs, "_DIR", str(folder))
    cold = figures()
    [entry] = [n for n in os.listdir(folder) if n.endswith(".prog")]  # and its executable beside it
    warm = figures()
    (folder / entry).write_bytes(b"corrupt")
    rebuilt = figures()
    batch.clear_compiled()
    for other in (cold, warm, rebuilt):
        for a, b in zip(plain, other):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.all(np.isfinite(plain.energy)) and plain.energy.min() > 10.0  # real motions, tens of J
    assert [n for n in os.listdir(folder) if n.endswith(".prog")] == [entry]
    assert (folder / entry).read_bytes() != b"corrupt"


def test_api_evaluate_through_the_program_cache_keeps_dtypes_and_values(tmp_path, monkeypatch):
    """The public evaluate from the cache: a float32 robot stays float32 (the task's Python
    numbers stay weakly typed in the exported program) and every figure equals the traced one."""
    import jaxenergy as je

    task = je.paper_tc1()
    robot = je.ur5().astype(np.float32)
    params = np.array(je.nominal_params(task, "linear"), dtype=np.float32) + np.float32(0.05)
    monkeypatch.setattr(programs, "_DIR", None)
    plain = je.evaluate(task, "linear", params, robot=robot)
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    cached = je.evaluate(task, "linear", params, robot=robot)
    assert os.listdir(tmp_path) and cached.energy.dtype == plain.energy.dtype == np.float32
    for a, b in zip(jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(cached)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("damage", ["flip", "garbage"])
def test_executable_is_kept_and_a_corrupt_one_rebuilt(tmp_path, monkeypatch, damage):
    """compiled_program keeps the executable beside the exported program: a later call (the
    in-memory executables forgotten) loads it, compiling nothing; a corrupt one is not
    trusted (compiled again); the values equal NumPy's every time."""
    import time

    x, w = np.linspace(0, 1, 6), np.float64(0.4)
    ref = np.sin(x) * w + np.cos(x) ** 2
    nonce = float(time.time_ns() % 10**9)  # a module of its own: no XLA cache entry of an earlier run serves it

    def f(x, w):
        return _fn2(x, w) + 0.0 * jnp.minimum(x[0] - nonce, 0.0)  # + (-0.0): the same values

    def call():
        jax.clear_caches()
        with programs.CompileCounter() as c:
            g, _ = programs.compiled_program("k", f, (x, w), str(tmp_path))
            y = np.asarray(g(x, w))
        np.testing.assert_allclose(y, ref, rtol=1e-15, atol=1e-15)
        return c, y

    first, y0 = call()
    [exe] = [n for n in os.listdir(tmp_path) if n.endswith(".exe")]
    again, y1 = call()
    assert first.programs >= 1 and first.executables == 0 and (again.programs, again.executables) == (0, 1)
    data = (tmp_path / exe).read_bytes()
    bad = data[:-10] + bytes([data[-10] ^ 0xFF]) + data[-9:] if damage == "flip" else b"x"
    (tmp_path / exe).write_bytes(bad)
    rebuilt, y2 = call()  # never trusted: compiled again (XLA's cache holds no kept program)
    assert rebuilt.executables == 0 and rebuilt.programs >= 1
    np.testing.assert_array_equal(y0, y1)
    np.testing.assert_array_equal(y0, y2)


def test_kept_program_is_not_written_to_xla_cache(tmp_path, monkeypatch):
    """A kept program's compilation goes to its own ``.exe`` entry only: JAX's persistent cache
    (on in the test suite) receives no copy of it, while an ordinary jit still writes there."""
    import time

    from jax._src import compilation_cache

    if not compilation_cache.is_persistent_cache_enabled():
        pytest.skip("JAX's persistent compilation cache is off in this process")
    written = []
    real = compilation_cache.put_executable_and_time
    monkeypatch.setattr(compilation_cache, "put_executable_and_time",
                        lambda key, name, *a, **k: (written.append(name), real(key, name, *a, **k))[1])
    nonce = float(time.time_ns() % 10**9)  # modules of their own: no earlier entry serves them
    x = np.linspace(0, 1, 5)

    def f(x):
        return jnp.sin(x) + 0.0 * jnp.minimum(x[0] - nonce, 0.0)

    g, _ = programs.compiled_program("k", f, (x,), str(tmp_path))
    np.testing.assert_allclose(np.asarray(g(x)), np.sin(x), rtol=1e-15)
    assert [n for n in os.listdir(tmp_path) if n.endswith(".exe")]  # kept in its own entry
    assert written == []
    with jax._src.config.persistent_cache_min_compile_time_secs(0.0):
        jax.jit(lambda x: jnp.cos(x) - nonce)(x).block_until_ready()
    assert len(written) == 1  # the probe sees XLA's writes


def test_executable_key_follows_the_module_not_the_package(tmp_path, monkeypatch):
    """The executable's entry is keyed by the exported module: a new package fingerprint (a
    new exported entry) finds the executable of the same module; XLA_FLAGS, the arguments'
    types and the host CPU are part of the key."""
    x, w = np.linspace(0, 1, 4), np.float64(0.5)

    exp, _, _ = programs.exported_program("k", _fn2, (x, w), str(tmp_path))
    path = programs._executable_path("k", exp, (x, w), str(tmp_path))
    monkeypatch.setattr(programs, "_FINGERPRINT", "another-package")
    exp2, _, loaded = programs.exported_program("k", _fn2, (x, w), str(tmp_path))  # traced from another line
    assert not loaded and programs._executable_path("k", exp2, (x, w), str(tmp_path)) == path
    assert ".py\"" not in exp2.mlir_module()  # source locations stripped
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_fast_math=false")
    assert programs._executable_path("k", exp2, (x, w), str(tmp_path)) != path
    assert programs._executable_path("k", exp2, (x, np.float32(0.5)), str(tmp_path)) != path
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    base = programs._executable_path("k", exp2, (x, w), str(tmp_path))
    assert "flags" not in programs.host_cpu() and programs.host_cpu()  # the first block's values
    monkeypatch.setattr(programs, "host_cpu", lambda: "another CPU | avx512f")
    assert programs._executable_path("k", exp2, (x, w), str(tmp_path)) != base  # another machine's code


def test_lapack_set_up_only_for_programs_that_call_it(tmp_path):
    """Lowering an exported program skips JAX's LAPACK set-up only when the program has no
    LAPACK call; a program with one (a linear solve) still runs and matches NumPy."""
    A = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    b = np.array([1.0, -2.0, 0.5])
    solve, _ = programs.compiled_program("solve", jnp.linalg.solve, (A, b), str(tmp_path))
    np.testing.assert_allclose(np.asarray(solve(A, b)), np.linalg.solve(A, b), rtol=1e-14)
    again, loaded = programs.compiled_program("solve", jnp.linalg.solve, (A, b), str(tmp_path))  # its executable
    assert loaded and np.array_equal(np.asarray(again(A, b)), np.asarray(solve(A, b)))
    flags = {}
    for name, fn, args in (("solve", jnp.linalg.solve, (A, b)), ("f", _fn2, (b, np.float64(0.5)))):
        exp = programs._entry(name, fn, args, str(tmp_path), ())[0]
        with programs._lapack_only_if_called(exp):
            flags[name] = programs._SKIP_LAPACK.on
        assert not programs._SKIP_LAPACK.on
    assert flags == {"solve": False, "f": True}


def test_run_serves_one_program_per_shape(tmp_path, monkeypatch):
    """programs.run: traced once per shape in a process, read back (no tracing) in a later one,
    equal values; with no cache folder a plain jit."""
    calls = []

    def f(x, w):
        calls.append(1)
        return _fn2(x, w)

    x, w = np.linspace(0, 1, 9), np.float64(0.25)
    monkeypatch.setattr(programs, "_RUN", {})
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    a = programs.run("f", f, (x, w))
    programs.run("f", f, (x + 1, w))
    assert len(calls) == 1
    monkeypatch.setattr(programs, "_RUN", {})
    b = programs.run("f", f, (x, w))
    assert len(calls) == 1  # from disk
    monkeypatch.setattr(programs, "_DIR", None)
    c = programs.run("f", f, (x, w))
    assert len(calls) == 2
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(c))
    np.testing.assert_allclose(np.asarray(a), np.sin(x) * w + np.cos(x) ** 2, rtol=1e-15)


def test_prepare_compiles_in_the_background_for_run(tmp_path, monkeypatch):
    """programs.prepare: the program of those shapes is made in a background thread (traced
    there, once); run() of those shapes waits for it and traces nothing; other shapes still
    trace; without a cache folder prepare does nothing."""
    import threading

    threads = []

    def f(x, w):
        threads.append(threading.current_thread().name)
        return _fn2(x, w)

    x, w = np.linspace(0, 1, 9), np.float64(0.25)
    monkeypatch.setattr(programs, "_RUN", {})
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    programs.prepare("g", f, (np.zeros(9), np.float64(0.0)))
    programs.prepare("g", f, (np.zeros(9), np.float64(0.0)))  # once per shape
    a = programs.run("g", f, (x, w))
    assert len(threads) == 1 and threads[0].startswith("jaxenergy-programs")
    np.testing.assert_allclose(np.asarray(a), np.sin(x) * w + np.cos(x) ** 2, rtol=1e-15)
    programs.run("g", f, (np.linspace(0, 1, 5), w))
    assert len(threads) == 2 and threads[1] == threading.current_thread().name
    monkeypatch.setattr(programs, "_RUN", {})
    monkeypatch.setattr(programs, "_DIR", None)
    programs.prepare("g", f, (x, w))
    assert programs._RUN == {}


def test_warm_command_traces_and_compiles_nothing(tmp_path):
    """A second ``jaxenergy evaluate`` with the same cache folder: every program and its
    executable from the program cache (none exported, no XLA compilation or cache read); its
    numbers equal the first run's and a ``--no-cache`` run's."""
    import json
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=root, JAXENERGY_CACHE_DIR=str(tmp_path / "cache"))

    def run(i, *extra):
        report = tmp_path / f"r{i}.json"
        out = subprocess.run([sys.executable, "-m", "jaxenergy.cli", "evaluate", "paper-tc1", "--json", *extra],
                             env=dict(env, JAXENERGY_COMPILE_REPORT=str(report)), capture_output=True, text=True)
        assert out.returncode in (0, 3), out.stderr  # 3: the nominal motion is over a limit
        return json.loads(report.read_text()), out.stdout

    cold, first = run(0)
    warm, second = run(1)
    plain, third = run(2, "--no-cache")
    assert cold["exported"] >= 2 and cold["loaded"] == 0  # the pre-flight and the evaluation
    assert warm["exported"] == 0 and warm["loaded"] == cold["exported"]
    assert warm["programs"] == warm["cache_hits"] == 0 and warm["executables"] == warm["loaded"]  # no XLA at all
    assert plain["exported"] == plain["loaded"] == 0
    assert first == second == third and '"energy_J"' in first


@pytest.mark.slow
def test_verify_from_the_program_cache_equals_the_traced_check(tmp_path, monkeypatch):
    """The MuJoCo verification's plan and figures through the program cache (written, then read
    back untraced in a 'later process') equal the plainly traced ones exactly. Default-suite
    stand-in: test_run_serves_one_program_per_shape (programs.run, which serves them)."""
    from jaxenergy import simulate as sim
    from jaxenergy import verify as vf

    rows = [{"task": "paper-tc1", "profile": "poly5", "params": [0.2, -0.2, 4.9, 4.5]}]
    traced = []
    plan_state = sim.plan_state

    def counting(*a, **k):
        traced.append(1)
        return plan_state(*a, **k)

    monkeypatch.setattr(sim, "plan_state", counting)

    def check():
        monkeypatch.setattr(programs, "_RUN", {})
        return vf.verify_rows(rows, backend="mujoco")

    monkeypatch.setattr(programs, "_DIR", None)
    plain = check()
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    cold = check()
    n = len(traced)
    warm = check()
    kinds = sorted(os.path.splitext(x)[1] for x in os.listdir(tmp_path))
    # plan times and states, figures: read back; each program's executable beside it
    assert len(traced) == n == 2 and kinds == [".exe"] * 3 + [".prog"] * 3
    assert plain == cold == warm and plain[0]["ok"]


def test_halton_points_kept_on_disk_are_scipys_and_a_warm_process_skips_scipy(tmp_path, monkeypatch):
    """The screening's points from the cache folder equal SciPy's bit for bit; a process that
    finds them there does not import scipy.stats; a damaged entry is recomputed, not trusted."""
    import subprocess
    import sys

    from scipy.stats import qmc

    code = ("import sys, numpy as np; from jaxenergy import programs, optimizer as O; "
            f"programs.set_cache_dir({str(tmp_path)!r}); x = O.halton(300, 4, 3); "
            "np.save(sys.argv[1], x); print('scipy.stats' in sys.modules)")
    ref = qmc.Halton(d=4, scramble=True, seed=3).random(300)
    runs = []
    for i in range(2):
        out = tmp_path / f"x{i}.npy"
        res = subprocess.run([sys.executable, "-c", code, str(out)], check=True,
                             capture_output=True, text=True)
        runs.append(res.stdout.strip())
        np.testing.assert_array_equal(np.load(out), ref)
    assert runs == ["True", "False"], runs
    (entry,) = (tmp_path / "arrays").iterdir()
    data = bytearray(entry.read_bytes())
    data[-1] ^= 0xFF
    entry.write_bytes(bytes(data))
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))  # put back after the test (tests/conftest.py checks)
    x = programs.cached_array("halton", (300, 4, 3, __import__("scipy").__version__), (300, 4), lambda: ref)
    np.testing.assert_array_equal(x, ref)
    assert entry.read_bytes()[-8:] == ref.astype("<f8").tobytes()[-8:]


def test_prepare_evaluate_loads_a_kept_program_in_the_background(tmp_path, monkeypatch):
    """api.prepare_evaluate: with no entry for the shapes it does nothing; with one (another
    folder holding the same files: a later process) the program and its executable load in
    the background thread and the evaluate that follows waits for them; the figures equal the
    traced ones bit for bit."""
    import shutil
    import threading

    import jaxenergy as je
    from jaxenergy import api

    task = je.paper_tc1()
    params = np.asarray(je.nominal_params(task, "linear")) + 0.03
    where = []
    executable = programs.executable

    def watched(*a, **k):
        where.append(threading.current_thread().name)
        return executable(*a, **k)

    monkeypatch.setattr(programs, "executable", watched)
    monkeypatch.setattr(programs, "_DIR", None)
    plain = je.evaluate(task, "linear", params, limits=True)
    first = tmp_path / "first"
    monkeypatch.setattr(programs, "_DIR", str(first))
    api.prepare_evaluate(task, "linear", params, limits=True)  # nothing kept yet: no-op
    assert where == [] and not first.exists()
    cold = je.evaluate(task, "linear", params, limits=True)
    assert where == [threading.current_thread().name]
    later = tmp_path / "later"
    shutil.copytree(first, later)
    monkeypatch.setattr(programs, "_DIR", str(later))
    api.prepare_evaluate(task, "linear", params, limits=True)
    warm = je.evaluate(task, "linear", params, limits=True)
    assert len(where) == 2 and where[1].startswith("jaxenergy-programs")
    for other in (cold, warm):
        for a, b in zip(jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(other)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_cached_arrays_round_trip_and_a_damaged_entry_is_recomputed(tmp_path, monkeypatch):
    """programs.cached_arrays: arrays of any shapes and dtypes (and none) come back equal bit for
    bit from the folder without computing; a damaged or truncated entry is recomputed and
    written again; another key is another entry; without a folder it only computes."""
    calls = []
    ref = (np.linspace(0.0, 1.0, 7).reshape(7, 1) / 3.0, np.arange(4, dtype=np.int32), np.zeros((0, 3)),
           np.asarray(np.pi))

    def compute():
        calls.append(1)
        return ref

    monkeypatch.setattr(programs, "_DIR", None)
    assert all(np.array_equal(a, b) for a, b in zip(programs.cached_arrays("t", (1,), compute), ref))
    assert len(calls) == 1 and not (tmp_path / "arrays").exists()
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))  # put back after the test (tests/conftest.py checks)
    for expected_calls in (2, 2):
        got = programs.cached_arrays("t", (1,), compute)
        assert len(calls) == expected_calls
        assert [(g.shape, g.dtype) for g in got] == [(r.shape, r.dtype) for r in ref]
        assert all(g.tobytes() == r.tobytes() for g, r in zip(got, ref))
    (entry,) = (tmp_path / "arrays").iterdir()
    for damage in (lambda d: d[:-3], lambda d: d[:-1] + bytes([d[-1] ^ 0xFF]), lambda d: b""):
        entry.write_bytes(damage(entry.read_bytes()))
        got = programs.cached_arrays("t", (1,), compute)
        assert all(g.tobytes() == r.tobytes() for g, r in zip(got, ref))
    assert len(calls) == 5
    assert programs.cached_arrays("t", (1,), compute)[0].tobytes() == ref[0].tobytes() and len(calls) == 5
    assert programs.cached_arrays("t", (2,), lambda: ()) == () and len(list((tmp_path / "arrays").iterdir())) == 2
    assert programs.cached_arrays("t", (2,), compute) == ()  # read back, not computed
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setattr(programs, "_DIR", str(blocked))  # a folder that cannot be made: the work, not the entry
    assert programs.cached_arrays("t", (3,), compute)[1].tobytes() == ref[1].tobytes() and len(calls) == 6
    assert programs.cached_array("h", (1,), (7, 1), lambda: ref[0]).tobytes() == ref[0].tobytes()
