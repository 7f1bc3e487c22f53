"""Fuzz test of the task-file loader: every input either loads into a valid Task or
raises the one-line TaskError; never any other exception.

Inputs: near-valid documents (the paper's keys with plausible and boundary values, the three
bound forms, then random deletions, replacements and additions of keys, tables and values of
every TOML type: nan, inf, huge integers, dates, unicode strings, nested arrays and tables),
the same documents truncated or spliced as text, and arbitrary text. A loaded task must pass
:func:`validate_task` and survive a :func:`task_to_toml` round trip unchanged.

Default suite: 300 examples; ``-m slow``: 10,000 examples, and at least 10 % of them must load
and 10 % must fail (so the fuzz reaches both the deep rules and the error paths).
"""

import collections
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxenergy.errors import TaskError
from jaxenergy.task import ANGLES, Task
from jaxenergy.taskfile import MAX_SAMPLES, SECTIONS, loads_task, task_to_toml, validate_task

# ---------------------------------------------------------------------------------------
# A small, independent TOML writer for generated documents.


def _toml_str(s: str) -> str:
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    return "".join(out) + '"'


def _key(k: str) -> str:
    if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k):
        return k
    return _toml_str(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    return v.isoformat()  # date, time


def to_toml(doc: dict) -> str:
    lines = [f"{_key(k)} = {_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_key(k)}]")
            lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# Strategies.

KNOWN_KEYS = sorted({k for keys in SECTIONS.values() for k in keys} | set(SECTIONS) | {"name"})
keys = st.one_of(st.sampled_from(KNOWN_KEYS + ["speed", "foo", "Path", "dt ", ""]), st.text(max_size=8))

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-7.0, 7.0),
    st.integers(-3, 3),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**320),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(ANGLES + ("spin", "Pitch", "")),
    st.dates(),
    st.times(),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=7),
                                                       st.dictionaries(keys, inner, max_size=4)),
                      max_leaves=10)


def vec(n, lo, hi):
    return st.lists(st.one_of(st.floats(lo, hi), st.integers(int(lo), int(hi))), min_size=n, max_size=n)


@st.composite
def valid_doc(draw):
    """A document that satisfies every rule by construction (the three bound forms)."""
    duration = draw(st.floats(0.05, 3.0))
    dt = duration * draw(st.floats(1e-4, 0.3))
    ramp = dt + draw(st.floats(0.0, 1.0)) * (duration / 2 - dt)
    free = draw(st.permutations(list(ANGLES)))[:draw(st.integers(0, 3))]
    nominal = draw(vec(3, -7.0, 7.0))
    orient = {"nominal": nominal, "free": free}
    form = draw(st.sampled_from(["bound", "table", "lists"]))
    if form == "bound" and free:
        orient["bound"] = draw(st.one_of(st.floats(0.0, math.pi), st.sampled_from([0.0, math.pi, math.pi / 9])))
    elif form == "table" and free:
        orient["bound"] = {a: draw(st.floats(0.0, math.pi)) for a in free}
    elif form == "lists":
        orient["lower"] = [n - draw(st.floats(0.0, 1.0)) if ANGLES[i] in free else n for i, n in enumerate(nominal)]
        orient["upper"] = [n + draw(st.floats(0.0, 1.0)) if ANGLES[i] in free else n for i, n in enumerate(nominal)]
    doc = {"path": {"start": draw(vec(3, -1.5, 1.5)), "end": draw(vec(3, -1.5, 1.5)),
                    "duration": duration, "ramp": ramp},
           "orientation": orient, "sampling": {"dt": dt}}
    if draw(st.booleans()):
        doc["ik"] = {"reference": draw(vec(6, -6.5, 6.5))}
    if draw(st.booleans()):
        doc["name"] = draw(st.text(st.characters(exclude_categories=("C", "Z")) | st.just(" "), min_size=1,
                                   max_size=20))
    return doc


@st.composite
def boundary_doc(draw):
    """A document with the paper's keys and values at and across the rules' boundaries."""
    duration = draw(st.one_of(st.floats(0.01, 3.0), st.sampled_from([0.75, 1.25, 0.0, -1.0, 1e4, 1e5])))
    dt = draw(st.one_of(st.sampled_from([0.001, 0.01, 0.05, duration, 2 * duration]), st.floats(1e-4, 0.5)))
    ramp = draw(st.one_of(st.floats(0.0, 2.0), st.sampled_from([dt, duration / 2, 0.15, 0.312]),
                          st.floats(0.0, 1.0).map(lambda f: f * duration)))
    free = draw(st.lists(st.sampled_from(ANGLES + ("spin",)), max_size=4))
    nominal = draw(vec(3, -7.0, 7.0))
    orient = {"nominal": nominal, "free": free}
    form = draw(st.sampled_from(["bound", "table", "lists", "none"]))
    if form == "bound":
        orient["bound"] = draw(st.one_of(st.floats(-1.0, 4.0), st.sampled_from([0.0, math.pi, math.pi / 9])))
    elif form == "table":
        names = draw(st.lists(st.sampled_from(ANGLES), unique=True, max_size=3))
        orient["bound"] = {a: draw(st.floats(-0.1, 3.3)) for a in names}
    elif form == "lists":
        orient["lower"] = [n - draw(st.floats(-0.2, 1.0)) for n in nominal]
        orient["upper"] = [n + draw(st.floats(-0.2, 1.0)) for n in nominal]
    doc = {"path": {"start": draw(vec(3, -1.5, 1.5)), "end": draw(vec(3, -1.5, 1.5)),
                    "duration": duration, "ramp": ramp},
           "orientation": orient}
    if draw(st.booleans()):
        doc["sampling"] = {"dt": dt}
    return doc


@st.composite
def near_valid(draw):
    """A valid or boundary document, then (half the time) 1-3 random mutations, as TOML text."""
    doc = draw(st.one_of(valid_doc(), boundary_doc()))
    n_mutations = draw(st.sampled_from([0, 0, 0, 1, 2, 3]))
    for _ in range(n_mutations):
        op = draw(st.sampled_from(["delete", "replace", "add", "add_top", "replace_table"]))
        tables = [k for k, v in doc.items() if isinstance(v, dict)]
        if op in ("delete", "replace", "add") and tables:
            t = draw(st.sampled_from(tables))
            ks = list(doc[t])
            if op == "delete" and ks:
                del doc[t][draw(st.sampled_from(ks))]
            elif op == "replace" and ks:
                doc[t][draw(st.sampled_from(ks))] = draw(values)
            elif op == "add":
                doc[t][draw(keys)] = draw(values)
        elif op == "add_top":
            doc[draw(keys)] = draw(st.one_of(values, st.dictionaries(keys, values, max_size=3)))
        elif op == "replace_table" and tables:
            doc[draw(st.sampled_from(tables))] = draw(st.dictionaries(keys, values, max_size=3))
    return to_toml(doc)


@st.composite
def mangled(draw):
    """A near-valid document cut short or with a random splice of text."""
    text = draw(near_valid())
    i = draw(st.integers(0, len(text)))
    if draw(st.booleans()):
        return text[:i]
    return text[:i] + draw(st.text(max_size=6)) + text[i + draw(st.integers(0, 4)):]


documents = st.one_of(near_valid(), near_valid(), near_valid(), mangled(), st.text(max_size=200),
                      st.integers(1, 3000).map(lambda n: "a = " + "[" * n + "]" * n))


# ---------------------------------------------------------------------------------------
# The property.


def outcome(text: str) -> str:
    """'loaded' or 'error'; any other exception propagates and fails the test."""
    try:
        task = loads_task(text, source="fuzz.toml")
    except TaskError as e:
        msg = str(e)
        assert len(msg.splitlines()) == 1 and msg.startswith("task file fuzz.toml: "), msg
        return "error"
    assert isinstance(task, Task)
    assert validate_task(task) is task
    assert loads_task(task_to_toml(task)) == task
    assert 2 <= task.samples <= MAX_SAMPLES
    assert 0 < task.dt < task.duration and task.dt <= task.ramp <= task.duration / 2
    for i in range(3):
        assert task.lower[i] <= task.nominal[i] <= task.upper[i]
    return "loaded"


FUZZ = dict(deadline=None, database=None, derandomize=True,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])


@settings(max_examples=300, **FUZZ)
@given(documents)
def test_loader_fuzz(text):
    outcome(text)


@pytest.mark.slow
def test_loader_fuzz_10000():
    counts = collections.Counter()

    @settings(max_examples=10_000, **FUZZ)
    @given(documents)
    def run(text):
        counts[outcome(text)] += 1

    run()
    total = sum(counts.values())
    assert total >= 10_000, counts
    assert counts["loaded"] >= total // 10 and counts["error"] >= total // 10, counts


def test_fuzz_reaches_both_outcomes():
    """The near-valid generator yields loadable tasks and errors (the fuzz is not vacuous)."""
    counts = collections.Counter()

    @settings(max_examples=100, **FUZZ)
    @given(near_valid())
    def run(text):
        counts[outcome(text)] += 1

    run()
    assert counts["loaded"] >= 10 and counts["error"] >= 10, counts
