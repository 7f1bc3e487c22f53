"""Lowered programs kept on disk (``jax.export``, StableHLO), so a later process skips tracing.

:func:`load_or_export` returns a callable for ``fn`` at the shapes of ``args``: from the cache
folder when an entry for the same key exists and checks out, else traced, exported, written
atomically and kept. Entries that fail their checksum or do not deserialize are rebuilt, never
trusted. The key and the file layout are in docs/performance.md ("Program cache").
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import math
import os
import pickle
import tempfile
import threading
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import export

log = logging.getLogger(__name__)

MAGIC = b"jaxenergy-program\n"
SCHEMA = "1"
_PACKAGE = os.path.dirname(os.path.abspath(__file__))
_FINGERPRINT: str | None = None
_DIR: str | None = None  # the entries' folder; None: no program cache (plain tracing)


def set_cache_dir(path: str | None) -> None:
    """Keep exported programs in ``path`` (None: off); the CLI sets it with the XLA cache."""
    global _DIR
    _DIR = None if path is None else os.fspath(path)


def cache_dir() -> str | None:
    """The folder of the program cache, or None when it is off."""
    return _DIR


def package_fingerprint() -> str:
    """Hash of every module of the installed package (a change of any may change a program)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        h = hashlib.sha256()
        for name in sorted(os.listdir(_PACKAGE)):
            if name.endswith(".py"):
                with open(os.path.join(_PACKAGE, name), "rb") as f:
                    h.update(name.encode() + b"\0" + f.read())
        _FINGERPRINT = h.hexdigest()[:16]
    return _FINGERPRINT


def program_key(name: str, args, static=()) -> str:
    """Everything that shapes a program: its name and static settings, the arguments' tree,
    shapes and dtypes, the package, JAX and jaxlib, the backend and the float width."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    import jaxlib

    parts = [SCHEMA, name, repr(static), str(tree),
             repr(leaf_signature(leaves)),
             package_fingerprint(), jax.__version__, jaxlib.__version__, jax.default_backend(),
             str(jax.device_count()), str(bool(jax.config.jax_enable_x64))]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:32]


def _read(path: str):
    """(exported, out_tree) of a cache entry, or None when absent, truncated or corrupt."""
    body = _read_checked(path, MAGIC)
    if body is None:
        return None
    try:
        n = int.from_bytes(body[:8], "little")
        out_tree = pickle.loads(body[8:8 + n])
        return export.deserialize(bytearray(body[8 + n:])), out_tree
    except Exception as e:  # noqa: BLE001 - a bad entry of any kind is rebuilt
        log.debug("program cache entry %s unreadable (%s): rebuilt", path, e)
        return None


def _read_checked(path: str, magic: bytes) -> bytes | None:
    """The body of a file :func:`_write_checked` wrote, or None when absent, truncated, of
    another kind (``magic``) or failing its SHA-256."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    head = len(magic)
    if not data.startswith(magic) or len(data) < head + 32:
        return None
    body = data[head + 32:]
    return body if hashlib.sha256(body).digest() == data[head:head + 32] else None


def _write(path: str, exp, out_tree) -> None:
    tree = pickle.dumps(out_tree)
    _write_checked(path, MAGIC, len(tree).to_bytes(8, "little") + tree + bytes(exp.serialize()))


def _write_checked(path: str, magic: bytes, body: bytes) -> None:
    """Write ``magic``, the SHA-256 of ``body`` and ``body`` to ``path`` atomically."""
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(magic + hashlib.sha256(body).digest() + body)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


ARRAYS_MAGIC = b"jaxenergy-arrays\n"


def cached_array(name: str, key: tuple, shape: tuple, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """A float64 host array of ``shape`` that ``compute`` returns for ``key``, kept in the cache
    folder (``arrays/``) so that a later process neither recomputes it nor imports what computes
    it; an entry that fails its checksum or its shape is recomputed and written again."""
    if _DIR is None:
        return np.asarray(compute(), dtype=np.float64)

    def checked():
        x = np.asarray(compute(), dtype=np.float64)
        if x.shape != tuple(shape):
            raise ValueError(f"cached_array {name}: computed shape {x.shape}, expected {tuple(shape)}")
        return (x,)

    def fits(arrays):
        return len(arrays) == 1 and arrays[0].shape == tuple(shape) and arrays[0].dtype == np.float64

    (x,) = _kept_arrays(name, [SCHEMA, name, repr(key), repr(shape)], checked, fits)
    return x


def cached_arrays(name: str, key: tuple, compute: Callable[[], tuple]) -> tuple:
    """The host arrays (any shapes and dtypes) that ``compute`` returns for ``key``, kept in the
    cache folder (``arrays/``) with what their bits depend on besides ``key``: the package's
    modules (:func:`package_fingerprint`) and the machine that computes (:func:`compute_environment`).
    A later process reads them instead of computing: the same bits, no dispatch, no compile. An
    entry that fails its checksum or does not parse is recomputed and written again. Without a
    cache folder, ``compute()`` as NumPy arrays."""
    def host():
        return tuple(np.asarray(x) for x in compute())

    if _DIR is None:
        return host()
    return _kept_arrays(name, [SCHEMA, name, repr(key), package_fingerprint(), *compute_environment()], host)


def _kept_arrays(name: str, parts: list, compute: Callable[[], tuple],
                 fits: Callable[[tuple], bool] = lambda arrays: True) -> tuple:
    """The entry ``arrays/<name>-<hash of parts>.bin`` (the arrays' shapes and dtypes, then their
    bytes, checksummed) where it reads back and ``fits``, else ``compute()`` written there; a
    folder that cannot be written costs the entry, not the work."""
    digest = hashlib.sha256("\0".join(parts).encode()).hexdigest()
    path = os.path.join(_DIR, "arrays", f"{name}-{digest[:32]}.bin")
    body = _read_checked(path, ARRAYS_MAGIC)
    if body is not None:
        try:
            n = int.from_bytes(body[:8], "little")
            layout, data, out = json.loads(body[8:8 + n]), memoryview(body)[8 + n:], []
            for shape, dtype in layout:
                size = np.dtype(dtype).itemsize * math.prod(shape)
                out.append(np.frombuffer(data[:size], dtype=dtype).reshape(shape).copy())
                data = data[size:]
            if not len(data) and fits(tuple(out)):
                return tuple(out)
        except (ValueError, TypeError, KeyError):
            pass
    arrays = compute()
    layout = json.dumps([[list(x.shape), x.dtype.str] for x in arrays]).encode()
    try:
        _write_checked(path, ARRAYS_MAGIC, len(layout).to_bytes(8, "little") + layout
                       + b"".join(np.ascontiguousarray(x).tobytes() for x in arrays))
    except OSError as e:
        log.warning("cache entry %s not written (%s)", path, e)
    return arrays


def compute_environment() -> tuple:
    """What XLA's results depend on besides the program: the JAX and jaxlib versions, the
    backend and its version, the device count and device, ``XLA_FLAGS``, the float width and
    the host CPU (:func:`host_cpu`): part of the keys of kept executables and arrays."""
    import jaxlib

    device = jax.devices()[0]
    return (jax.__version__, jaxlib.__version__, device.client.platform, device.client.platform_version,
            str(jax.device_count()), str(device.id), os.environ.get("XLA_FLAGS", ""),
            str(bool(jax.config.jax_enable_x64)), host_cpu())


def _weak(x) -> bool:
    """A leaf that JAX types weakly (a Python number, or an array traced from one): it does not
    promote the arrays it meets, so it must stay weak in the exported program too."""
    return bool(getattr(x, "weak_type", False)) or (isinstance(x, (bool, int, float, complex))
                                                    and not isinstance(x, np.generic))


def _dtype(x) -> np.dtype:
    return np.dtype(x.dtype) if hasattr(x, "dtype") else np.dtype(jnp.result_type(x))  # no dispatch


def leaf_signature(args) -> tuple:
    """Shape, dtype and weak typing of every leaf of ``args``: what a program is compiled for."""
    return tuple((tuple(np.shape(x)), _dtype(x).str, _weak(x)) for x in jax.tree_util.tree_leaves(args))


def _specs(leaves):
    return [jax.ShapeDtypeStruct(np.shape(x), _dtype(x), weak_type=_weak(x)) for x in leaves]


def _export(fn: Callable, leaves, in_tree):
    """(exported, out_tree) of ``fn`` traced at the leaves' shapes, inputs and outputs flat."""
    out_tree = []

    def flat(*xs):
        out_leaves, tree = jax.tree_util.tree_flatten(fn(*jax.tree_util.tree_unflatten(in_tree, xs)))
        out_tree.append(tree)
        return out_leaves

    # lowered without Python tracebacks in the MLIR locations: each op's location is its name
    # alone (``jit(flat)/.../mul``, no file or line), so the module, and its executable's key,
    # does not depend on the lines of the code that traced it; a JAX without that option
    # lowers with them and :func:`_without_locations` strips them after the export
    names_only = _jax_setting("traceback_in_locations_limit", 0)
    with names_only or contextlib.nullcontext():
        exp = export.export(jax.jit(flat))(*_specs(leaves))
    return (exp if names_only else _without_locations(exp)), out_tree[0]


def _jax_setting(name: str, value):
    """The context in which JAX's setting ``name`` (``jax._src.config``) is ``value`` in this
    thread only, or None for a JAX without that setting."""
    try:
        from jax._src import config as jax_config

        return getattr(jax_config, name)(value)
    except (ImportError, AttributeError, TypeError):  # another jax
        return None


def _without_locations(exp):
    """The exported program with its source locations stripped (MLIR's ``strip-debuginfo``):
    the module, and so its executable's key (:func:`_executable_path`), depend on the program
    alone, not on the lines of the code that traced it. The ops are the same; the exported
    program as it was where the pass is not available."""
    try:
        from jax._src.export import _export as X
        from jax._src.interpreters import mlir as jmlir
        from jax._src.lib.mlir import ir, passmanager

        with jmlir.make_ir_context():
            module = ir.Module.parse(exp.mlir_module())
            passmanager.PassManager.parse("builtin.module(strip-debuginfo)").run(module.operation)
            return dataclasses.replace(exp, mlir_module_serialized=X._module_to_bytecode(module))
    except Exception as e:  # noqa: BLE001 - another jax: the locations stay in the key
        log.debug("exported program kept with its source locations (%s)", e)
        return exp


def _entry_path(name: str, args, cache_dir: str, static) -> str:
    return os.path.join(cache_dir, program_key(name, args, static) + ".prog")


def has_entry(name: str, args, static=()) -> bool:
    """Whether the program cache holds an entry of ``name`` for arguments shaped like ``args``
    (its checksum is verified when it is read)."""
    return _DIR is not None and os.path.exists(_entry_path(name, args, _DIR, static))


def _entry(name: str, fn: Callable, args, cache_dir: str, static):
    """(exported, out_tree, loaded) for ``fn`` at ``args``' shapes: read, or exported and written."""
    leaves, in_tree = jax.tree_util.tree_flatten(args)
    path = _entry_path(name, args, cache_dir, static)
    entry = _read(path)
    for c in _COUNTERS:
        c.loaded += entry is not None
        c.exported += entry is None
    if entry is not None:
        return (*entry, True)
    exp, out_tree = _export(fn, leaves, in_tree)
    try:
        _write(path, exp, out_tree)
    except OSError as e:
        log.warning("program cache %s not written (%s)", path, e)
    return exp, out_tree, False


def _unflattening(fn_flat: Callable, out_tree) -> Callable:
    def call(*a):
        return jax.tree_util.tree_unflatten(out_tree, fn_flat(*jax.tree_util.tree_leaves(a)))

    return call


def load_or_export(name: str, fn: Callable, args, cache_dir: str | None, static=()) -> tuple[Callable, bool]:
    """A jitted callable computing ``fn(*args)`` for arguments shaped like ``args``.

    Args:
      name, static: identify the program (``static``: hashable settings closed over by ``fn``).
      fn: a traceable function of the pytree ``args``; it returns a pytree.
      cache_dir: the folder of the entries (None: no disk, plain ``jax.jit``).

    Returns:
      ``(call, loaded)``: ``call(*args)`` returns what ``fn`` returns; ``loaded`` says the program
      came from disk (no tracing of ``fn``).
    """
    if cache_dir is None:
        return jax.jit(fn), False
    exp, out_tree, loaded = _entry(name, fn, args, cache_dir, static)
    return _unflattening(jax.jit(exp.call), out_tree), loaded


def compiled_program(name: str, fn: Callable, args, cache_dir: str, static=()) -> tuple[Callable, bool]:
    """:func:`load_or_export`, compiled ahead of time for exactly ``args``' shapes: the two
    halves :func:`exported_program` and :func:`executable` (the executable kept in the cache
    folder too, so that a later process neither traces, nor lowers, nor compiles)."""
    exp, out_tree, loaded = exported_program(name, fn, args, cache_dir, static)
    return executable(name, exp, out_tree, args, cache_dir), loaded


def exported_program(name: str, fn: Callable, args, cache_dir: str, static=()):
    """``(exported, out_tree, loaded)``: the entry of ``fn`` at ``args``' shapes read, or traced,
    exported and written (``loaded``: read)."""
    return _entry(name, fn, args, cache_dir, static)


def lowered_program(name: str, fn: Callable, args, cache_dir: str, static=()) -> tuple[Callable, bool]:
    """:func:`compiled_program` up to XLA's compilation: ``(compile, loaded)``, traced (or read)
    and lowered in this thread; ``compile()`` returns the call (its kept executable, else XLA's
    compilation, kept). Neither XLA's compilation nor loading an executable holds the GIL:
    another thread may run ``compile`` while this one goes on."""
    exp, out_tree, loaded = exported_program(name, fn, args, cache_dir, static)
    path = _executable_path(name, exp, args, cache_dir)
    if os.path.exists(path):  # kept: nothing to lower (a corrupt entry is compiled again there)
        return (lambda: executable(name, exp, out_tree, args, cache_dir)), loaded
    lowered = _lower(exp, args)
    return (lambda: _unflattening(_compile_lowered(lowered, path), out_tree)), loaded


EXE_MAGIC = b"jaxenergy-executable\n"


@functools.lru_cache(maxsize=None)
def host_cpu() -> str:
    """The host CPU's identity for keys of machine code: its model and instruction-set flags
    (Linux ``/proc/cpuinfo``; elsewhere the platform's names). A cache folder shared by
    machines (a network home) then never hands one CPU another's machine code."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            fields = {}
            for line in f:
                if not line.strip():
                    break  # the first processor's block
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
        return " | ".join(fields.get(k, "") for k in ("vendor_id", "model name", "flags", "Features", "CPU part"))
    except OSError:
        import platform

        return f"{platform.machine()} | {platform.processor()}"


def _executable_path(name: str, exp, args, cache_dir: str) -> str:
    """The entry of an exported program's executable: keyed by the exported module itself (its
    source locations stripped at export, so a package change that leaves the program as it was
    keeps it), its calling convention,
    the arguments' signature, and what XLA's own cache keys a compilation by besides the
    module: jaxlib, the backend and its version, the devices, ``XLA_FLAGS``, and the host CPU
    (:func:`host_cpu`; an exported program read back has lost its inputs' weak types: the
    signature says them)."""
    parts = [SCHEMA, name, repr(leaf_signature(args)),
             repr(([(a.shape, str(a.dtype)) for a in (*exp.in_avals, *exp.out_avals)], exp.module_kept_var_idx,
                   exp.calling_convention_version, exp.platforms, exp.nr_devices, exp.ordered_effects)),
             *compute_environment()]
    h = hashlib.sha256("\0".join(parts).encode() + b"\0")
    h.update(bytes(exp.mlir_module_serialized))
    return os.path.join(cache_dir, h.hexdigest()[:32] + ".exe")


def _read_executable(path: str):
    """The compiled program of an executable entry, or None when absent, corrupt or not loadable."""
    body = _read_checked(path, EXE_MAGIC)
    if body is None:
        return None
    try:
        from jax.experimental import serialize_executable

        n = int.from_bytes(body[:8], "little")
        in_tree, out_tree = pickle.loads(body[8:8 + n])
        return serialize_executable.deserialize_and_load(body[8 + n:], in_tree, out_tree)
    except Exception as e:  # noqa: BLE001 - a bad entry of any kind is rebuilt
        log.debug("executable %s not loadable (%s): compiled again", path, e)
        return None


def executable(name: str, exp, out_tree, args, cache_dir: str) -> Callable:
    """The callable (pytrees in and out) of an :func:`exported_program` for ``args``' shapes:
    its executable read from the cache folder, else compiled and written there. Loading an
    executable runs without the GIL (XLA rebuilds it), so an :func:`in_background` thread can
    do it while the caller works."""
    path = _executable_path(name, exp, args, cache_dir)
    if _calls_lapack(bytes(exp.mlir_module_serialized)):  # the set-up lowering does (_lapack_only_if_called)
        from jax._src.export import _export as X

        X._ensure_backends_initialized(exp.platforms)
    compiled = _read_executable(path)
    for c in _COUNTERS:
        c.executables += compiled is not None
    if compiled is None:
        compiled = _compile(exp, args, path)
    return _unflattening(compiled, out_tree)


def _lower(exp, args):
    """The exported program lowered for ``args``' shapes, its jit named for kept programs so that
    XLA's cache holds none written before the executables were kept."""
    def kept_program(*leaves):
        return exp.call(*leaves)

    with _lapack_only_if_called(exp):
        return jax.jit(kept_program).lower(*_specs(jax.tree_util.tree_leaves(args)))


def _compile(exp, args, path: str):
    """Compile an exported program and keep its executable at ``path`` (:func:`_compile_lowered`)."""
    return _compile_lowered(_lower(exp, args), path)


def _compile_lowered(lowered, path: str):
    """Compile a lowered program and keep its executable at ``path`` (not in XLA's cache:
    :func:`_kept_not_in_xla_cache`). Only an executable compiled here is written: one that XLA's
    persistent cache served (an entry written before) serializes without its machine code
    (jaxlib 0.10; loading it fails)."""
    hits = _hits_in_this_thread()
    with _kept_not_in_xla_cache():
        compiled = lowered.compile()
    if _hits_in_this_thread() == hits:
        try:
            from jax.experimental import serialize_executable

            blob, in_tree, out_tree = serialize_executable.serialize(compiled)
            trees = pickle.dumps((in_tree, out_tree))
            _write_checked(path, EXE_MAGIC, len(trees).to_bytes(8, "little") + trees + blob)
        except Exception as e:  # noqa: BLE001 - not kept: the next process compiles it again
            log.debug("executable %s not written (%s)", path, e)
    return compiled


_HITS = threading.local()
_WATCHING = False


def _on_hit(name: str, **_):
    if name == "/jax/compilation_cache/cache_hits":
        _HITS.n = getattr(_HITS, "n", 0) + 1


def _hits_in_this_thread() -> int:
    """XLA persistent-cache hits of this thread so far (JAX records the event in the thread
    that compiles)."""
    global _WATCHING
    if not _WATCHING:
        jax.monitoring.register_event_listener(_on_hit)
        _WATCHING = True
    return getattr(_HITS, "n", 0)


def _kept_not_in_xla_cache():
    """A kept program's XLA compilation is not written to XLA's cache (JAX's write threshold
    made infinite for this compile, in this thread; XLA's cache is still read): its executable
    is kept in its own ``.exe`` entry, which a later process loads, and a copy in XLA's cache
    would cost the serialization and compression again (0.2 s after the compile of
    ``evaluate``'s program, on the way to its result) and the disk twice. A program whose
    executable could not be written is compiled again by the next process. A JAX without
    that setting: its global threshold applies."""
    return _jax_setting("persistent_cache_min_compile_time_secs", float("inf")) or contextlib.nullcontext()


_RUN: dict = {}
_POOL = None  # the thread of prepare()'s compilations, made on first use


def _run_key(name, args, static):
    return (name, static, _DIR, jax.tree_util.tree_structure(args), leaf_signature(args))


def _program(name: str, fn: Callable, args, static):
    folder = _DIR
    return jax.jit(fn) if folder is None else compiled_program(name, fn, args, folder, static)[0]


def run(name: str, fn: Callable, args, static=()):
    """``fn(*args)`` by a program kept per process and, where the cache is on, on disk
    (:func:`compiled_program`): the helper of entry-point modules whose checks run once per
    command (one dispatch, no tracing in a warm process). ``fn`` must be the same function for
    one ``name`` and ``static``. A program :func:`prepare` started is waited for."""
    key = _run_key(name, args, static)
    call = _RUN.get(key)
    if call is None:
        call = _RUN[key] = _program(name, fn, args, static)
    elif isinstance(call, concurrent.futures.Future):
        call = _RUN[key] = call.result()
    return call(*args)


def prepare(name: str, fn: Callable, args, static=()) -> None:
    """Start making :func:`run`'s program for arguments shaped like ``args`` (their values
    unused) in a background thread, without waiting: XLA compiles without the GIL, so the
    compile overlaps the caller's next work; the first :func:`run` of those shapes waits for
    what is left, and a compile error surfaces there. Only where the cache is on (else a no-op:
    ``run`` traces with ``jax.jit``)."""
    key = _run_key(name, args, static)
    if _DIR is None or key in _RUN:
        return
    _RUN[key] = in_background(_program, name, fn, args, static)


def in_background(fn: Callable, *args) -> concurrent.futures.Future:
    """``fn(*args)`` in the thread of :func:`prepare`'s compilations (made on first use), one
    at a time in the order submitted; the Future's ``result()`` waits and re-raises."""
    global _POOL
    if _POOL is None:
        _POOL = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="jaxenergy-programs")
    return _POOL.submit(fn, *args)


_SKIP_LAPACK = threading.local()


def _calls_lapack(module: bytes) -> bool:
    """Whether a serialized module names one of jaxlib's LAPACK custom-call targets (the module's
    source locations may say "lapack" too: a false yes only costs the set-up)."""
    try:
        from jax._src.lib import lapack

        targets = [name.encode() for name in lapack._lapack.registrations()]
    except Exception:  # noqa: BLE001 - another jaxlib: set LAPACK up whenever the word appears
        targets = [b"lapack"]
    return any(t in module for t in targets) or not targets


_PATCHED = False


@contextlib.contextmanager
def _lapack_only_if_called(exp):
    """While lowering an exported program in this thread: skip JAX's LAPACK set-up (an import of
    SciPy, about 0.5 s) unless the program calls LAPACK. JAX's lowering of an exported call sets
    it up for every CPU program; a program without a LAPACK custom call never uses it."""
    global _PATCHED
    from jax._src.export import _export as X

    original = getattr(X, "_ensure_backends_initialized", None)
    if not _PATCHED and original is not None:
        def ensure(platforms):
            if not getattr(_SKIP_LAPACK, "on", False):
                original(platforms)

        X._ensure_backends_initialized = ensure
        _PATCHED = True
    _SKIP_LAPACK.on = not _calls_lapack(bytes(exp.mlir_module_serialized))
    try:
        yield
    finally:
        _SKIP_LAPACK.on = False


# ---------------------------------------------------------------------------------------
# Counting what a command compiles (jax.monitoring events).

_EVENTS = {"/jax/core/compile/backend_compile_duration": "compile",
           "/jax/core/compile/jaxpr_trace_duration": "trace",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower"}
_COUNTERS: list = []
_LISTENING = False


class CompileCounter:
    """Programs compiled, and seconds of tracing, lowering and XLA compilation, while active.

    ``with CompileCounter() as c: ...`` then ``c.programs``, ``c.seconds`` (dict). Counts every
    XLA compilation of the process in that span (persistent-cache hits included: they still
    pass through the backend's compile step, at the cost of a load), from ``jax.monitoring``;
    and the program-cache entries read (``loaded``) and traced and written (``exported``), and
    the kept executables loaded (``executables``, no XLA compilation).
    ``JAXENERGY_COMPILE_REPORT=FILE`` in the environment writes the whole process's counts to
    FILE (JSON) at exit: a warm command shows ``exported`` 0 and ``programs == cache_hits``
    (0 where every program's executable is kept).
    """

    def __init__(self):
        self.programs = 0
        self.cache_hits = 0
        self.loaded = 0
        self.exported = 0
        self.executables = 0
        self.seconds = {"trace": 0.0, "lower": 0.0, "compile": 0.0}

    def __enter__(self):
        _listen()
        _COUNTERS.append(self)
        return self

    def __exit__(self, *exc):
        _COUNTERS.remove(self)
        return False

    def as_dict(self) -> dict:
        return {"programs": self.programs, "cache_hits": self.cache_hits, "loaded": self.loaded,
                "exported": self.exported, "executables": self.executables,
                **{f"{k}_s": round(v, 3) for k, v in self.seconds.items()}}


def _on_duration(name: str, seconds: float, **_):
    kind = _EVENTS.get(name)
    if kind is None:
        return
    for c in _COUNTERS:
        c.seconds[kind] += seconds
        if kind == "compile":
            c.programs += 1


def _on_event(name: str, **_):
    if name == "/jax/compilation_cache/cache_hits":
        for c in _COUNTERS:
            c.cache_hits += 1


def _listen() -> None:
    global _LISTENING
    if not _LISTENING:
        jax.monitoring.register_event_duration_secs_listener(_on_duration)
        jax.monitoring.register_event_listener(_on_event)
        _LISTENING = True


def _report_at_exit(path: str) -> None:
    import atexit
    import json

    counter = CompileCounter().__enter__()

    def write():
        with open(path, "w") as f:
            json.dump(counter.as_dict(), f)

    atexit.register(write)


if os.environ.get("JAXENERGY_COMPILE_REPORT"):  # a debug option of the process, off by default
    _report_at_exit(os.environ["JAXENERGY_COMPILE_REPORT"])


__all__ = ["leaf_signature", "set_cache_dir", "cache_dir", "has_entry", "load_or_export", "compiled_program",
           "exported_program", "lowered_program", "executable", "run", "prepare", "in_background", "program_key",
           "package_fingerprint", "cached_array", "cached_arrays", "compute_environment", "CompileCounter"]
