"""Test configuration: which package is tested, XLA's backend optimisation level (tests/paths.py),
time limits, float64, strict promotion, seeded RNG, one versioned compilation cache kept between
runs, the files' grouping on xdist workers and a per-file table of durations."""

import json
import os
import shutil
import sys
import sysconfig
import tempfile
import time

from paths import add_test_xla_flag

add_test_xla_flag()  # XLA reads XLA_FLAGS when JAX creates its backend: before any computation

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxenergy  # noqa: E402
from jaxenergy import batch as _batch  # noqa: E402
from jaxenergy.batch import enable_compilation_cache  # noqa: E402
from jaxenergy.config import collect_garbage_rarely, enable_x64, set_cpu_xla_flags  # noqa: E402
from paths import INSTALLED, ROOT  # noqa: E402

# Installed mode (CI): the package must come from site-packages, never from the checkout, so a
# module or data file the wheel leaves out fails the tests that need it. PYTHONSAFEPATH keeps
# subprocesses started in the checkout (cwd, a script's folder) from importing it too; a study
# script run as a subprocess that inserts the checkout into its own path still would (none of
# the tests does: they load experiments/*.py in-process, where jaxenergy is already imported).
if INSTALLED:
    _where = os.path.realpath(jaxenergy.__file__)
    _site = os.path.realpath(sysconfig.get_paths()["purelib"])
    if not _where.startswith(_site + os.sep) or _where.startswith(os.path.realpath(ROOT) + os.sep):
        raise pytest.UsageError(f"JAXENERGY_TEST_INSTALLED=1 but jaxenergy was imported from {_where}: expected "
                                f"the installed package under {_site} (run pytest outside the checkout)")
    os.environ["PYTHONSAFEPATH"] = "1"
    # scripts/bench.py puts this folder (else the checkout) first on its path: an empty one
    os.environ.setdefault("JAXENERGY_BENCH_ROOT", tempfile.mkdtemp(prefix="jaxenergy-no-source-"))

# Time limits (pytest-timeout; the default suite's 600 s is pyproject.toml's): a slow test gets
# 1,800 s unless it carries its own @pytest.mark.timeout.
SLOW_TIMEOUT_S = 1800


# One compilation cache for every test session of this environment, so a second run is warm:
# JAX's persistent cache of XLA executables and the program cache of exported kernels, switched
# on for the whole process (the command line run in-process uses the same folder). The folder
# is named by the versions that shape its entries (Python, jax, jaxlib, the package's
# fingerprint); other versions' folders beside it are removed. Beside the package under test:
# the checkout's .venv/cache, or <venv>/cache for an installed package (`make test INSTALLED=1`),
# unless JAXENERGY_CACHE_DIR is set already. Tests of the caches use their own folders.
def _test_cache_dir() -> str:
    import jaxlib

    from jaxenergy import programs

    name = (f"tests-py{sys.version_info[0]}.{sys.version_info[1]}-jax{jax.__version__}-"
            f"jaxlib{jaxlib.__version__}-{programs.package_fingerprint()}")
    base = os.path.join(sys.prefix if INSTALLED else os.path.join(ROOT, ".venv"), "cache")
    try:
        for old in os.listdir(base):
            if old.startswith("tests-") and old != name:
                shutil.rmtree(os.path.join(base, old), ignore_errors=True)
    except OSError:
        pass
    return os.path.join(base, name)


def _atomic_cache_writes() -> None:
    """JAX's file cache writes an entry in place, so the other xdist worker may read it half
    written (a warning and a recompile) or two writers may interleave: written to a temporary
    file and renamed instead (the entry appears whole or not at all)."""
    try:
        from jax._src import lru_cache
    except ImportError:
        return
    plain_put = lru_cache.LRUCache.put

    def put(self, key, value):
        if getattr(self, "eviction_enabled", True) or not hasattr(lru_cache, "_CACHE_SUFFIX"):
            return plain_put(self, key, value)
        path = self.path / f"{key}{lru_cache._CACHE_SUFFIX}"
        if path.exists():
            return
        fd, tmp = tempfile.mkstemp(dir=self.path, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(value)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    lru_cache.LRUCache.put = put


if not os.environ.get("JAXENERGY_CACHE_DIR"):
    os.environ["JAXENERGY_CACHE_DIR"] = _test_cache_dir()
_atomic_cache_writes()
# Every compilation to XLA's cache, however short (the commands keep those under 0.2 s out):
# the suite compiles some 2,700 small programs, which a second run then reads (a warm
# test_paths.py: 3.1 s of compile against 9.2 s). In the module, so that the command line run
# in-process (enable_compilation_cache again) keeps it.
_batch.MIN_CACHED_COMPILE_S = 0.0
enable_compilation_cache(os.environ["JAXENERGY_CACHE_DIR"])

# Before the first computation (import jaxenergy above has set it already; a no-op then): without
# the CPU flag XLA:CPU compiles take about twice as long (docs/performance.md).
set_cpu_xla_flags()
enable_x64()
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(autouse=True)
def _caches_as_the_session_set_them():
    """A test that points the program cache or XLA's cache elsewhere (a folder of its own) must
    put it back: else the worker's later tests compile into that folder or without a cache, a
    warm run recompiles what they compiled, and the suite's timing depends on file order."""
    from jaxenergy import programs

    before = (programs.cache_dir(), jax.config.jax_compilation_cache_dir)
    yield
    after = (programs.cache_dir(), jax.config.jax_compilation_cache_dir)
    assert after == before, f"the test left the caches at {after}: expected {before} (the session's)"


@pytest.fixture
def rng():
    """Seeded NumPy generator (each test gets the same stream)."""
    return np.random.default_rng(0)


# ---------------------------------------------------------------------------------------
# Files on xdist workers (`--dist loadgroup`): a file's tests stay on one worker (its module
# fixtures built once) unless the file names a group of its own (`pytestmark =
# pytest.mark.xdist_group(...)`: files that compile the same programs, whose in-memory
# executables the group then shares). With the durations of the previous run in the cache
# folder, the groups go out longest first, so that no long file starts last.
DURATIONS = "durations.json"


def _group(item) -> str:
    mark = item.get_closest_marker("xdist_group")
    if mark is not None:
        return str(mark.args[0] if mark.args else mark.kwargs.get("name", "default"))
    return item.nodeid.split("::")[0]


def _suite(config) -> str:
    """The suite a session runs (its -m expression): each suite keeps its own durations."""
    return config.getoption("markexpr", "") or ""


def _all_durations() -> dict:
    try:
        with open(os.path.join(os.environ["JAXENERGY_CACHE_DIR"], DURATIONS)) as f:
            data = json.load(f)
        return {str(s): {str(k): float(v) for k, v in g.items()} for s, g in data.items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return {}


def _previous_durations(config) -> dict:
    return _all_durations().get(_suite(config), {})


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(_group(item)))
    seconds = _previous_durations(config)
    if seconds and os.environ.get("PYTEST_XDIST_WORKER"):
        # every worker sorts alike (the same file); the controller keeps this order
        # (pytest_configure); unknown groups (new files) first: their length is unknown
        first = {}
        for i, item in enumerate(items):
            first.setdefault(_group(item), i)
        items.sort(key=lambda it: (-seconds.get(_group(it), float("inf")), first[_group(it)]))


# ---------------------------------------------------------------------------------------
# Per-file durations (setup, call and teardown of every test, summed over the file) and what
# each file compiled (XLA compilations and persistent-cache hits, seconds of tracing, lowering
# and compiling, from jax.monitoring), printed at the end of the session, longest first, and
# written to the cache folder for the next run's order of groups.
_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace_s",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
           "/jax/core/compile/backend_compile_duration": "compile_s"}
_COMPILES = {"programs": 0, "hits": 0, "trace_s": 0.0, "lower_s": 0.0, "compile_s": 0.0, "cpu_s": 0.0}
_SEEN = dict(_COMPILES)


def _on_duration(name, seconds, **_):
    kind = _EVENTS.get(name)
    if kind is not None:
        _COMPILES[kind] += seconds
        _COMPILES["programs"] += kind == "compile_s"


def _on_event(name, **_):
    if name == "/jax/compilation_cache/cache_hits":
        _COMPILES["hits"] += 1


jax.monitoring.register_event_duration_secs_listener(_on_duration)
jax.monitoring.register_event_listener(_on_event)

# JAXENERGY_TEST_PROGRAMS=<folder>: every worker writes which XLA programs (persistent-cache
# keys) each file compiled, to find the files that share programs (one group).
_PROGRAMS_LOG = os.environ.get("JAXENERGY_TEST_PROGRAMS")
_CURRENT = {"file": None}
_KEYS: dict = {}
if _PROGRAMS_LOG:
    import logging

    class _KeyLog(logging.Handler):
        def emit(self, record):
            if record.msg.startswith(("Persistent compilation cache hit", "PERSISTENT COMPILATION CACHE MISS")):
                _KEYS.setdefault(_CURRENT["file"], []).append([record.args[0], record.args[1],
                                                                 record.msg.startswith("Persistent")])

    _compiler_log = logging.getLogger("jax._src.compiler")
    _compiler_log.setLevel(logging.DEBUG)
    _compiler_log.addHandler(_KeyLog(logging.DEBUG))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    _COMPILES["cpu_s"] = time.process_time()
    delta = {k: _COMPILES[k] - _SEEN[k] for k in _COMPILES}
    _SEEN.update(_COMPILES)
    report.user_properties = list(report.user_properties) + [("jax_compiles", delta), ("xdist_group", _group(item))]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _CURRENT["file"] = item.nodeid.split("::")[0]
    yield


def pytest_sessionfinish(session):
    if _PROGRAMS_LOG and _KEYS:
        os.makedirs(_PROGRAMS_LOG, exist_ok=True)
        name = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(os.path.join(_PROGRAMS_LOG, f"programs-{name}-{os.getpid()}.json"), "w") as f:
            json.dump(_KEYS, f)


class _PerFile:
    def __init__(self):
        self.files, self.groups, self.workers = {}, {}, {}
        self.t0 = time.time()

    def pytest_runtest_logreport(self, report):
        props = dict(report.user_properties)
        node = getattr(getattr(report, "node", None), "gateway", None)  # xdist: the worker's report
        busy = self.workers.setdefault(getattr(node, "id", "main"), [0.0, float("inf"), 0.0])
        busy[0] += report.duration
        busy[1] = min(busy[1], getattr(report, "start", self.t0) - self.t0)
        busy[2] = max(busy[2], getattr(report, "stop", self.t0) - self.t0)
        row = self.files.setdefault(report.nodeid.split("::")[0], {"tests": 0, "s": 0.0, **dict.fromkeys(_COMPILES, 0)})
        row["s"] += report.duration
        row["tests"] += report.when == "call" or (report.when == "setup" and not report.passed)
        for k, v in props.get("jax_compiles", {}).items():
            row[k] += v
        group = props.get("xdist_group")
        if group is not None:
            self.groups[group] = self.groups.get(group, 0.0) + report.duration

    def pytest_terminal_summary(self, terminalreporter):
        if not self.files:
            return
        rows = sorted(self.files.items(), key=lambda kv: -kv[1]["s"])
        total = sum(r["s"] for _, r in rows)
        tr = terminalreporter
        tr.write_sep("=", f"durations per file ({total:.1f} s of tests in all)")
        tr.write_line("seconds: setup, call and teardown of the file's tests; cpu: its process's CPU time; "
                      "trace, lower, compile: JAX's seconds; compiled: XLA compilations (hits: from the disk cache); "
                      f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
        tr.write_line(f"{'seconds':>8} {'share':>6} {'tests':>5} {'cpu':>7} {'trace':>6} {'lower':>6} {'compile':>7} "
                      f"{'compiled':>8} {'hits':>5}  file")
        for name, r in rows:
            tr.write_line(f"{r['s']:8.1f} {r['s'] / max(total, 1e-9):6.1%} {r['tests']:5d} {r['cpu_s']:7.1f} "
                          f"{r['trace_s']:6.1f} {r['lower_s']:6.1f} {r['compile_s']:7.1f} {r['programs']:8d} "
                          f"{r['hits']:5d}  {name}")
        # each worker's share and span (from the session's start): where the run waits for one worker
        tr.write_line("workers: " + "; ".join(f"{w} {b[0]:.1f} s of tests, {b[1]:.1f}-{b[2]:.1f} s"
                                              for w, b in sorted(self.workers.items())))
        if self.groups:
            _write_durations(tr.config, self.groups)


def _write_durations(config, groups: dict) -> None:
    folder = os.environ["JAXENERGY_CACHE_DIR"]
    data = _all_durations()
    # a run of some files keeps the others' figures
    data[_suite(config)] = {**data.get(_suite(config), {}), **{k: round(v, 2) for k, v in groups.items()}}
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-durations-")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=0, sort_keys=True)
        os.replace(tmp, os.path.join(folder, DURATIONS))
    except OSError:
        pass


def pytest_collection_finish(session):
    """Every test module is imported: freeze them, the package and JAX out of the garbage
    collector's later scans (the tests trace thousands of programs; docs/performance.md,
    "Garbage collection")."""
    collect_garbage_rarely()


def pytest_configure(config):
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        config.pluginmanager.register(_PerFile(), "jaxenergy-durations-per-file")
        if _previous_durations(config) and hasattr(config.option, "loadscopereorder"):
            config.option.loadscopereorder = False  # the workers' order: longest group first
