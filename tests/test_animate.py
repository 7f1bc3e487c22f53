"""jaxenergy animate: the arm following a row's motion beside the nominal one, the drawn power
under them; frame count and size of the GIF, and of the MP4 where ffmpeg exists (read from the
file's boxes; without ffmpeg a one-line error before any work), on CPU without OpenGL
(matplotlib, Agg), the drawn chain against FK, and bad input (one line, exit 2, nothing written)."""

import json
import os

import numpy as np
import pytest
from PIL import Image

from jaxenergy import animate as A
from jaxenergy import cli
from jaxenergy.kinematics import fk
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1

TC1 = paper_tc1()


def _row(tmp_path):
    path = tmp_path / "row.json"
    path.write_text(json.dumps({"task": "paper-tc1", "profile": "linear", "params": [0.1, -0.1, 4.6, 4.9]}))
    return str(path)


def _main(capsys, argv):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_skeleton_is_the_dh_chain(rng):
    robot = ur5()
    q = rng.uniform(-np.pi, np.pi, 6)
    pts = A.skeleton(robot, q)
    assert pts.shape == (14, 3)
    np.testing.assert_allclose(pts[0], 0.0)
    np.testing.assert_allclose(pts[1], [0.0, 0.0, float(robot.dh_d[0])], atol=1e-15)  # d_1 along the base z
    np.testing.assert_allclose(pts[-1], np.asarray(fk(robot, q)[1]), atol=1e-14)       # the tool point
    # each link drawn as its DH lengths: |d_i| along z_{i-1}, then |a_i| (alpha turns, no length)
    seg = np.linalg.norm(np.diff(pts[:-1], axis=0), axis=1)
    np.testing.assert_allclose(seg[0::2], np.abs(robot.dh_d), atol=1e-14)
    np.testing.assert_allclose(seg[1::2], np.abs(robot.dh_a), atol=1e-14)


@pytest.mark.parametrize("argv, part", [
    (["--out", "OUT.png"], "expected a .gif or .mp4 file"),
    (["--out", "OUT.gif", "--size", "big"], "--size 'big': expected WIDTHxHEIGHT"),
    (["--out", "OUT.gif", "--size", "33x33"], "even widths and heights"),
    (["--out", "OUT.gif", "--frames", "1"], "--frames 1: expected an integer in [2, 2000]"),
    (["--out", "OUT.gif", "--fps", "0"], "--fps 0.0"),
    (["--out", "OUT.gif", "--row", "2"], "--row 2"),
    (["--out", "FOLDER"], "is a folder"),
])
def test_animate_bad_input(tmp_path, capsys, argv, part):
    (tmp_path / "FOLDER").mkdir()
    argv = [a.replace("OUT", str(tmp_path / "OUT")).replace("FOLDER", str(tmp_path / "FOLDER")) for a in argv]
    results = _row(tmp_path)
    before = sorted(os.listdir(tmp_path))
    rc, _, err = _main(capsys, ["animate", results] + argv)
    assert rc == 2 and len(err.splitlines()) == 1 and part in err, err
    assert sorted(os.listdir(tmp_path)) == before


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(A.shutil, "which", lambda name: None)
    rc, _, err = _main(capsys, ["animate", _row(tmp_path), "--out", str(tmp_path / "m.mp4")])
    assert rc == 2 and len(err.splitlines()) == 1
    assert "mp4 needs ffmpeg, which is not installed" in err and ".gif" in err
    assert not (tmp_path / "m.mp4").exists()


def test_mp4_with_ffmpeg_off_path_fails_before_any_work(tmp_path, capsys, monkeypatch):
    """PATH without ffmpeg: the error comes before the results file is read (a missing one
    would otherwise be the error) and before any plan is computed."""
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    called = []
    monkeypatch.setattr(A, "scene", lambda *a, **k: called.append(1))
    rc, _, err = _main(capsys, ["animate", str(tmp_path / "absent.json"), "--out", str(tmp_path / "m.mp4")])
    assert rc == 2 and len(err.splitlines()) == 1 and "mp4 needs ffmpeg" in err and "absent.json" not in err
    assert not called and sorted(os.listdir(tmp_path)) == ["bin"]


def _mp4_boxes(data, start=0, end=None):
    """{type: [payload, ...]} of the ISO base media boxes in data[start:end], descending into
    the containers on the way to the sample table (ISO/IEC 14496-12)."""
    end = len(data) if end is None else end
    out = {}
    while start + 8 <= end:
        size = int.from_bytes(data[start:start + 4], "big")
        kind = data[start + 4:start + 8].decode("latin-1")
        head = 8
        if size == 1:
            size, head = int.from_bytes(data[start + 8:start + 16], "big"), 16
        size = size or end - start
        body = (start + head, start + size)
        out.setdefault(kind, []).append(data[body[0]:body[1]])
        if kind in ("moov", "trak", "mdia", "minf", "stbl"):
            for k, v in _mp4_boxes(data, *body).items():
                out.setdefault(k, []).extend(v)
        start += size
    return out


@pytest.mark.skipif(A.shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_frames_and_size_with_ffmpeg(tmp_path, capsys):
    out = tmp_path / "m.mp4"
    rc, stdout, err = _main(capsys, ["animate", _row(tmp_path), "--out", str(out), "--frames", "4", "--fps", "5",
                                     "--size", "320x240", "--renderer", "matplotlib"])
    assert rc == 0, err
    assert stdout.startswith(f"wrote {out}: 4 frames at 5 fps, 320x240 (matplotlib)")
    boxes = _mp4_boxes(out.read_bytes())
    assert "ftyp" in boxes and len(boxes["trak"]) == 1                 # one video track
    stsz = boxes["stsz"][0]                                               # sample sizes: one per frame
    assert int.from_bytes(stsz[8:12], "big") == 4
    tkhd = boxes["tkhd"][0]                                               # width, height: 16.16 fixed point
    assert (int.from_bytes(tkhd[-8:-4], "big") >> 16, int.from_bytes(tkhd[-4:], "big") >> 16) == (320, 240)
    mdhd = boxes["mdhd"][0]                                               # duration / time scale = 4 / 5 s
    scale, duration = int.from_bytes(mdhd[12:16], "big"), int.from_bytes(mdhd[16:20], "big")
    assert duration / scale == pytest.approx(4 / 5)
    assert sorted(os.listdir(tmp_path)) == ["m.mp4", "row.json"]           # written atomically, no leftovers


def test_gif_frames_and_size_without_gl(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    out = tmp_path / "m.gif"
    rc, stdout, err = _main(capsys, ["animate", _row(tmp_path), "--out", str(out), "--frames", "4", "--fps", "5",
                                     "--size", "320x240", "--renderer", "matplotlib"])
    assert rc == 0, err
    assert stdout.startswith(f"wrote {out}: 4 frames at 5 fps, 320x240 (matplotlib)")
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (320, 240) and im.n_frames == 4
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(3)
        last = np.asarray(im.convert("RGB"))
    assert first.std() > 10 and np.any(first != last)           # drawn, and the arm moved
    # the scene: the motion and the nominal one, energies as evaluate reports them
    from jaxenergy.export import read_motion

    sc = A.scene(read_motion(_row(tmp_path)), 4)
    np.testing.assert_array_equal(sc.frames, [0, 250, 500, 750])
    assert sc.energy_nominal_J == pytest.approx(82.2184, abs=1e-4)   # README: tc1 nominal 82.22 J
    assert sc.energy_J == pytest.approx(86.2996, abs=1e-4)           # evaluate paper-tc1 --profile linear


@pytest.mark.slow
def test_mujoco_renderer_where_egl_exists(tmp_path):
    """With an OpenGL context (EGL, headless) the arms are MuJoCo's rendering of the MJCF."""
    import subprocess
    import sys

    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); mujoco.Renderer(m, 64, 64)")
    env = dict(os.environ, MUJOCO_GL="egl")
    if subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, timeout=120).returncode != 0:
        pytest.skip("no EGL context on this machine")
    out = tmp_path / "m.gif"
    proc = subprocess.run([sys.executable, "-m", "jaxenergy", "animate", _row(tmp_path), "--out", str(out),
                           "--frames", "3", "--size", "320x240", "--renderer", "mujoco"], env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "3 frames at 25 fps, 320x240 (mujoco)" in proc.stdout
    with Image.open(out) as im:
        assert im.size == (320, 240) and im.n_frames == 3
