"""Files written and everyday use of the command line ("Files" and "Everyday use").

* File modes: :func:`jaxenergy.results.atomic_write` leaves a file as ``open(path, "w")``
  would: a new file follows the umask, an existing file keeps its mode, a symbolic link is
  followed (its target replaced, the link kept), a device is written in place.
* Output paths are checked before any work: an unwritable ``--out`` fails in under a second,
  before JAX is even imported, with one error line; a file that still fails after the work
  leaves the result printed and one line naming the path.
* The former tracebacks (``optimize --seed -1``, ``reproduce --out`` through a file or under
  /proc, an unusable ``JAXENERGY_CACHE_DIR``) are one-line errors with exit status 2.
* ``--help``, ``--version`` and argument errors import no JAX (``sys.modules`` in a
  subprocess); ``-q/-v`` on every command; progress with rate and ETA (tqdm); XLA's own log
  lines hidden by the command line only.
* Figures as PNG, SVG and PDF; titles inside the figure; coincident curves told apart.
"""

import io
import json
import logging
import os
import stat
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from jaxenergy import cli
from jaxenergy.results import atomic_write

JAXENERGY = os.path.join(os.path.dirname(sys.executable), "jaxenergy")


@pytest.fixture(autouse=True)
def _process_state(monkeypatch):
    """cli.main() sets TF_CPP_MIN_LOG_LEVEL and JAX's logger level: restored after each test."""
    monkeypatch.delenv("TF_CPP_MIN_LOG_LEVEL", raising=False)
    jax_logger = logging.getLogger("jax")
    level = jax_logger.level
    yield
    jax_logger.setLevel(level)
    log = logging.getLogger("jaxenergy")
    for h in list(log.handlers):
        log.removeHandler(h)
    log.setLevel(logging.NOTSET)


@pytest.fixture
def umask():
    """Set the process umask for one test (restored after)."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("TF_CPP_MIN_LOG_LEVEL", None)
    return env


# ---------------------------------------------------------------------------------------
# File modes and links.


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_follows_the_umask(tmp_path, umask, mask, expected):
    umask(mask)
    for name, data, mode in (("a.json", "{}", "w"), ("b.png", b"\x89PNG", "wb")):
        atomic_write(tmp_path / name, data, mode)
        assert _mode(tmp_path / name) == expected, name
    assert sorted(os.listdir(tmp_path)) == ["a.json", "b.png"]  # no temporary file left


@pytest.mark.parametrize("existing", [0o644, 0o640, 0o600, 0o664])
def test_overwriting_keeps_the_mode(tmp_path, umask, existing):
    umask(0o077)  # a umask that would give 0600 to a new file
    path = tmp_path / "results.json"
    path.write_text("old")
    os.chmod(path, existing)
    atomic_write(path, "new")
    assert path.read_text() == "new" and _mode(path) == existing


def test_a_symbolic_link_is_followed(tmp_path, umask):
    """Decision: writing to a link writes the file it points to (as open() does); the link stays."""
    umask(0o022)
    real = tmp_path / "shared" / "results.json"
    real.parent.mkdir()
    real.write_text("old")
    os.chmod(real, 0o664)
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    atomic_write(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new" and _mode(real) == 0o664
    assert sorted(os.listdir(real.parent)) == ["results.json"]
    # a link to a file not yet there creates it (and its folder), as open() would
    dangling = tmp_path / "next.json"
    dangling.symlink_to(tmp_path / "later" / "next.json")
    atomic_write(dangling, "x")
    assert dangling.is_symlink() and (tmp_path / "later" / "next.json").read_text() == "x"
    assert _mode(tmp_path / "later" / "next.json") == 0o644


def test_a_device_is_written_in_place():
    atomic_write("/dev/null", "nothing")  # not replaced by a regular file
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_failed_write_leaves_nothing(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(IsADirectoryError):
        atomic_write(tmp_path / "taken", "x")
    assert sorted(os.listdir(tmp_path)) == ["taken"] and not os.listdir(tmp_path / "taken")


# ---------------------------------------------------------------------------------------
# Output paths checked before the work; former tracebacks; no JAX for help and errors.

# In a fresh process: main(argv), its time from the import of the CLI on, whether JAX was imported.
_HARNESS = """
import json, sys, time
t = time.perf_counter()
from jaxenergy.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    rc = main(argv)
    out.append({"rc": rc, "s": time.perf_counter() - t, "jax": "jax" in sys.modules})
print(json.dumps(out))
"""


def _run(argvs, **kw):
    proc = subprocess.run([sys.executable, "-c", _HARNESS, json.dumps(argvs)], capture_output=True, text=True,
                          env=_env(), timeout=300, **kw)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1]), proc.stderr


def _bad_paths(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    rows = tmp_path / "rows.json"
    rows.write_text(json.dumps({"task": "paper-tc1", "profile": "none", "params": []}))
    opt = ["optimize", "paper-tc1", "--profile", "constant"]
    return [
        ([*opt, "--out", "/proc/jaxenergy-test.json"], "/proc/jaxenergy-test.json", "cannot create files in /proc"),
        ([*opt, "--out", f"{a_file}/r.json"], f"{a_file}/r.json", "is not a folder"),
        ([*opt, "--out", str(tmp_path)], str(tmp_path), "is a folder"),
        (["reproduce", "--out", f"{a_file}/results"], f"{a_file}/results", "is not a folder"),
        (["reproduce", "--out", "/proc/jaxenergy-test"], "/proc/jaxenergy-test", "cannot create files in /proc"),
        (["reproduce", "--out", str(a_file)], str(a_file), "exists and is not a folder"),
        (["verify", str(rows), "--out", "/proc/jaxenergy-test.json"], "/proc/jaxenergy-test.json", "/proc"),
        (["verify", str(rows), "--mjcf", str(tmp_path)], str(tmp_path), "is a folder"),
    ]


def test_unwritable_outputs_fail_at_once(tmp_path):
    """Each bad output path: exit 2, one line naming it, in under a second, before any
    optimisation (JAX is not even imported)."""
    cases = _bad_paths(tmp_path)
    for argv, path, reason in cases:
        [r], err = _run([argv])
        assert r["rc"] == 2, (argv, err)
        lines = err.splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert lines[0].startswith("jaxenergy: error: output ") and path in lines[0] and reason in lines[0], lines
        assert not r["jax"] and r["s"] < 1.0, (argv, r)


def test_seed_minus_one_is_an_argument_error():
    [r], err = _run([["optimize", "paper-tc1", "--profile", "constant", "--seed", "-1"]])
    assert r["rc"] == 2 and not r["jax"]
    assert err.splitlines() == ["jaxenergy: error: argument --seed: '-1': expected an integer >= 0"]


@pytest.mark.parametrize("where, reason", [
    ("/proc/jaxenergy-cache", "No such file or directory"),
    ("{file}", "exists and is not a folder"),
    ("{file}/xla", "a part of the path is not a folder"),
])
def test_unusable_compilation_cache_is_one_line(tmp_path, capsys, monkeypatch, where, reason):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    path = where.format(file=a_file)
    monkeypatch.setenv("JAXENERGY_CACHE_DIR", path)
    rc = cli.main(["evaluate", "paper-tc1"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"jaxenergy: error: compilation cache folder {path}: {reason}")
    assert "JAXENERGY_CACHE_DIR" in lines[0] and "--no-cache" in lines[0]


def test_the_tests_keep_out_of_the_users_cache():
    """tests/conftest.py points JAXENERGY_CACHE_DIR at a folder of the test session (unless
    it was set before, e.g. by CI): the command line run in-process caches its compilations
    there, not in ~/.cache."""
    path = os.environ["JAXENERGY_CACHE_DIR"]
    assert cli.use_compilation_cache() == path and os.path.isdir(path)
    default = os.path.join(os.path.expanduser("~"), ".cache", "jaxenergy", "xla")
    assert os.path.realpath(path) != os.path.realpath(default)


def test_a_file_that_fails_after_the_work_leaves_the_result_printed(tmp_path, capsys, monkeypatch):
    """The early check passed, the folder went away during the work: the result is on stdout,
    one error line names the path, exit status 2. (The command is a stand-in that prints and
    saves as ``cmd_optimize`` does, without the optimisation.)"""
    folder = tmp_path / "out"
    folder.mkdir()
    target = folder / "best.json"
    result = {"energy_J": 67.2, "params": [-0.349, 0.349, 5.06, 5.06]}

    def work(args):
        folder.rmdir()
        folder.write_text("a file now")
        cli.save_json(args, args.out, result)
        cli.print_json(result)
        return 0

    monkeypatch.setattr(cli, "cmd_optimize", work)
    rc = cli.main(["optimize", "paper-tc1", "--profile", "trapezoidal", "--out", str(target), "--no-cache"])
    out, err = capsys.readouterr()
    assert rc == 2 and json.loads(out) == result
    assert err.splitlines() == [f"jaxenergy: error: could not write {target}: Not a directory "
                                "(the result is printed above)"]


def test_help_version_and_argument_errors_import_no_jax():
    argvs = [["--help"], ["evaluate", "--help"], ["optimize", "--help"], ["reproduce", "--help"], ["--version"],
             ["verify", "--help"],
             ["bogus"], ["optimize", "paper-tc1"], ["optimize", "paper-tc1", "--profile", "linear", "--seed", "x"],
             ["evaluate", "paper-tc1", "--params", "0.1,fast"], ["verify"], ["evaluate", "paper-tc1", "-q", "-v"],
             ["reproduce", "--format", "eps"], ["verify", "x.json", "--backend", "gpu"]]
    results, err = _run(argvs)
    assert [r["rc"] for r in results] == [0, 0, 0, 0, 0, 0, 2, 2, 2, 2, 2, 2, 2, 2]
    assert not any(r["jax"] for r in results), results
    assert "Traceback" not in err


def test_help_states_the_parameter_order():
    for command in ("evaluate", "optimize"):
        text = cli.build_parser()._subparsers._group_actions[0].choices[command].format_help()
        assert "pitch0,pitch_f,yaw0,yaw_f" in text and "pitch,yaw" in text, command


def test_version():
    version = metadata.version("jaxenergy")
    import jaxenergy

    assert jaxenergy.__version__ == version
    cmd = [JAXENERGY] if os.path.exists(JAXENERGY) else [sys.executable, "-m", "jaxenergy"]
    proc = subprocess.run([*cmd, "--version"], capture_output=True, text=True, env=_env(), timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"jaxenergy {version}" and proc.stderr == ""


# ---------------------------------------------------------------------------------------
# -q / -v, logging, progress.


def _subcommands():
    return cli.build_parser()._subparsers._group_actions[0].choices


@pytest.mark.parametrize("command, required", [("evaluate", ["t"]), ("optimize", ["t", "--profile", "linear"]),
                                               ("reproduce", []), ("verify", ["r.json"]),
                                               ("export", ["r.json", "--format", "csv", "--out", "m.csv"]),
                                               ("animate", ["r.json", "--out", "m.gif"])])
def test_every_command_takes_quiet_verbose_and_no_cache(command, required):
    assert set(_subcommands()) == {"evaluate", "optimize", "reproduce", "verify", "export", "animate"}
    parser = cli.build_parser()
    for flag, attr in (("-q", "quiet"), ("--quiet", "quiet"), ("-v", "verbose"), ("--verbose", "verbose"),
                       ("--no-cache", "no_cache")):
        assert getattr(parser.parse_args([command, *required, flag]), attr) is True, (command, flag)


def test_quiet_and_verbose_through_logging(capsys):
    base = ["evaluate", "paper-tc1", "--no-cache"]
    outs = {}
    for flag in ("-q", None, "-v"):
        assert cli.main(base + ([flag] if flag else [])) == cli.EXIT_LIMITS   # test case 1: over the speed limit
        outs[flag] = capsys.readouterr()
    assert outs["-q"].out == outs[None].out == outs["-v"].out
    assert outs["-q"].err == "" and "debug" not in outs[None].err
    debug = [line for line in outs["-v"].err.splitlines() if line.startswith("jaxenergy: debug: ")]
    assert any(line.startswith("jaxenergy: debug: evaluate: ") for line in debug), outs["-v"].err
    assert logging.getLogger("jaxenergy").level == logging.DEBUG


def test_configure_logging_levels():
    stream = io.StringIO()
    log = logging.getLogger("jaxenergy")
    for verbosity, shown in ((-1, ["warning"]), (0, ["info", "warning"]), (1, ["debug", "info", "warning"])):
        stream.seek(0)
        stream.truncate()
        cli.configure_logging(verbosity, stream)
        log.debug("d")
        log.info("i")
        log.warning("w")
        expected = {"debug": "jaxenergy: debug: d", "info": "i", "warning": "jaxenergy: warning: w"}
        assert stream.getvalue().splitlines() == [expected[k] for k in shown]
    assert sum(isinstance(h, logging.StreamHandler) for h in log.handlers) == 1  # replaced, not added


def _optimiser_calls(p):
    for done in (0, 256, 512, 1024):
        p("screening", done, 1024)
    for step in (0, 30, 60):
        p("descent", step, 60)
    p("descent", 60, 60)  # the optimiser reports the end of a stage twice: one line
    p("final", 0, 1)
    p("final", 1, 1)


def test_progress_on_a_plain_stream_one_line_per_stage_with_rate():
    s = io.StringIO()
    p = cli.Progress(label="paper-tc1 trapezoidal energy", stream=s)
    _optimiser_calls(p)
    p.close()
    lines = s.getvalue().splitlines()
    assert "\r" not in s.getvalue() and len(lines) == 3, lines
    for line, stage, unit in zip(lines, ("screening", "descent", "final"), ("candidates/s", "steps/s", "checks/s")):
        assert line.startswith("[") and f"paper-tc1 trapezoidal energy {stage}: " in line and unit in line, line


def test_progress_rows_have_an_eta():
    s = io.StringIO()
    p = cli.Progress(4, stream=s)
    p.stage("paper-tc1 baseline")
    p.row_done(1, "paper-tc1 baseline: 82.2 J")
    p.row_done(2, "paper-tc1: 2 rows optimised")
    p.finish("done")
    lines = s.getvalue().splitlines()
    assert lines[1].startswith("[ 1/4 rows,") and ", ETA " in lines[1] and lines[1].endswith("82.2 J")
    assert lines[-1].startswith("[ 3/4 rows,") and lines[-1].endswith("done")


def test_progress_on_a_terminal_draws_tqdm_bars():
    s = io.StringIO()
    p = cli.Progress(3, stream=s, label="paper-tc1", tty=True)
    _optimiser_calls(p)
    p.row_done(2, "2 rows")
    p.finish("done")
    text = s.getvalue()
    assert "\r" in text and "rows:" in text  # bars redrawn in place, the rows' bar among them
    assert "paper-tc1 screening" in text and "candidates/s" in text and "<" in text  # tqdm's [elapsed<ETA, rate]
    assert "paper-tc1 screening: 1024/1024 in " in text  # the stage's line, above the bars


# ---------------------------------------------------------------------------------------
# XLA's own log lines: hidden by the command line, not by importing the library.

_SLOW_FOLD = """
{setup}
import jax, jax.numpy as jnp, numpy as np
c = np.arange(32000, dtype=np.float32)  # a fold of ~3 s on the 2-core CPU idle (8000: under 1 s there)
print(float(jax.jit(lambda: jnp.sort(jnp.sin(jnp.asarray(c))))()[0]))
"""


def test_xla_banners_are_hidden_by_the_command_line():
    """XLA's slow-operation alarm ("Constant folding an instruction is taking > 1s", the same
    alarm as "Very slow compile?"), provoked by folding a sort of a constant."""
    def run(setup):
        proc = subprocess.run([sys.executable, "-c", _SLOW_FOLD.format(setup=setup)], capture_output=True, text=True,
                              env=_env(), timeout=300)
        assert proc.returncode == 0, proc.stderr
        return proc.stderr

    plain = run("import jaxenergy, jaxenergy.cli  # importing changes nothing")
    # a failure, not a skip: without the alarm the second run would prove nothing
    assert "slow_operation_alarm" in plain, "XLA's alarm did not fire (the fold took < 1 s): make _SLOW_FOLD slower"
    assert run("from jaxenergy.cli import quiet_native_logs; quiet_native_logs(0)") == ""


# ---------------------------------------------------------------------------------------
# Figures: vector formats, titles inside the figure, coincident curves.


def _series(n=101):
    t = np.linspace(0.0, 0.75, n)
    s = np.sin(2 * np.pi * t / 0.75)
    speed = np.stack([-400 * s, 260 * s, 380 * np.cos(t), 110 * s, -400 * s, 0 * t], axis=1)  # motor 1 = motor 5
    rpy = np.stack([0 * t, 0 * t, 4.712 + 0 * t], axis=1)
    opt = np.stack([0 * t, -0.349 + 0.698 * t / 0.75, 5.06 + 0 * t], axis=1)
    d = {"nominal_t": t, "nominal_motor_speed": speed, "nominal_tau_m": speed / 400, "nominal_power": speed / 4,
         "nominal_rpy": rpy, "optimal_rpy": opt, "nominal_drawn": 100 + 50 * s, "optimal_drawn": 90 + 40 * s}
    return {"paper-tc1": d}


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_figures_in_each_format(tmp_path, umask, fmt, magic):
    from jaxenergy.figures import FIGURES, paper_figures

    umask(0o022)
    paths = paper_figures(_series(), str(tmp_path / "a"), fmt)
    assert [os.path.basename(p) for p in paths] == [f"{name}.{fmt}" for name in FIGURES]
    again = paper_figures(_series(), str(tmp_path / "b"), fmt)
    for p, q in zip(paths, again):
        data = open(p, "rb").read()
        assert data.startswith(magic) and _mode(p) == 0o644
        if fmt != "png":
            assert data == open(q, "rb").read(), p  # no time stamp: the same figure, the same bytes


def test_reproduce_format_option(tmp_path, monkeypatch):
    """``reproduce --format`` offers the figures' formats (named in the CLI, which must not
    import the figures module to parse) and passes the choice on; png by default."""
    import jaxenergy.paper as R
    from jaxenergy.figures import FORMATS

    assert cli.FIGURE_FORMATS == FORMATS
    from jaxenergy.simulate import BACKENDS, FEEDFORWARD

    assert cli.VERIFY_BACKENDS == BACKENDS and cli.FEEDFORWARD_MODES == FEEDFORWARD
    text = _subcommands()["reproduce"].format_help()
    assert "--format {png,svg,pdf}" in text
    seen = []
    monkeypatch.setattr(R, "reproduce", lambda out, **kw: seen.append(kw["figure_format"]) or
                        {"rows": [], "timing": {"total_s": 0.0}, "figures": []})
    for argv, fmt in (([], "png"), (["--format", "pdf"], "pdf"), (["--format=svg"], "svg")):
        assert cli.main(["reproduce", "--out", str(tmp_path / "r"), *argv, "--no-cache", "-q"]) == 0
        assert seen[-1] == fmt


def test_bad_figure_format(tmp_path):
    from jaxenergy.figures import paper_figures

    with pytest.raises(ValueError, match="figure format 'eps': expected one of png, svg, pdf"):
        paper_figures(_series(), str(tmp_path), "eps")


def _title_overflow(fig) -> float:
    """How far [px] the widest title reaches past the figure's left or right edge (<= 0: inside)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    worst = -np.inf
    for ax in fig.axes:
        box = ax.title.get_window_extent(renderer)
        worst = max(worst, -box.x0, box.x1 - fig.bbox.width)
    return worst


def test_titles_fit_the_figure():
    import matplotlib.pyplot as plt

    from jaxenergy.figures import draw_figures

    figs = draw_figures(_series())
    try:
        for name, fig in figs.items():
            assert _title_overflow(fig) <= 0, name
    finally:
        for fig in figs.values():
            plt.close(fig)
    # the check sees a cut title: fig6 as it was drawn before (one-line title, 7 x 4 in)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([0.0, 0.75], [0.0, 350.0], label="nominal: 82.22 J")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("power drawn [W]")
    ax.set_title("Absorbed electric power: nominal vs energy-optimal (trapezoidal) (paper-tc1)")
    fig.tight_layout()
    assert _title_overflow(fig) > 0
    plt.close(fig)


def test_coincident_curves_are_told_apart():
    import matplotlib.pyplot as plt

    from jaxenergy.figures import coincident_curves, draw_figures

    speed = _series()["paper-tc1"]["nominal_motor_speed"]
    assert coincident_curves(speed) == [[4], [], [], [], [0], []]
    figs = draw_figures(_series())
    try:
        lines = figs["fig2_motor_speed"].axes[0].get_lines()
        labels = [line.get_label() for line in lines]
        assert labels[0] == "motor 1 (= motor 5)" and labels[4] == "motor 5 (= motor 1)"
        # motor 1 and 5: different dashes and markers, the markers at different samples
        assert lines[0].get_linestyle() != lines[4].get_linestyle()
        assert lines[0].get_marker() != lines[4].get_marker()
        assert lines[0].get_markevery() != lines[4].get_markevery()
    finally:
        for fig in figs.values():
            plt.close(fig)
