"""Reader defects found by an adversarial user: each reader refuses bad input with a ParseError
naming file:line (file and what for binary models), never another exception, never NaN or inf
passed on, never memory beyond the file's size."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conventions import Camera, Exterior, Interior
from conventions.cli import main
from conventions.io import ParseError, Scene, atomic_write_text
from conventions.io.bundler import BundlerModel, read_bal, read_bundler, scene_from_bundler, write_bundler
from conventions.io.camera_json import read_camera_json, write_camera_json
from conventions.io.opk import OPKTable, format_for, read_opk
from conventions.validation.real_data import load

FILE_LINE = r"^.+:\d+: "


@pytest.fixture(scope="module")
def balb():
    path, model, scene = load("balbianello", system="omega-phi-kappa")
    return path, model, scene


def _bundler_lines(balb):
    return open(balb[0]).read().splitlines()


BAL_TEXT = textwrap.dedent("""\
    1 2 2
    0 0 1.5 -2.5
    0 1 3.0 4.0
    0.01
    0.02
    0.03
    0.1
    0.2
    -5.0
    500.0
    0.0
    0.0
    1.0 2.0 3.0
    -1.0 0.5 2.0
""")


def _bal(tmp_path, text=BAL_TEXT):
    p = tmp_path / "p.txt"
    p.write_text(text)
    return p


# -- (3) non-finite numbers -------------------------------------------------------------------

@pytest.mark.parametrize("token", ["nan", "inf", "-inf", "1e400", "NaN"])
def test_bal_refuses_non_finite_numbers_with_file_line(tmp_path, token):
    lines = BAL_TEXT.splitlines()
    for ln in (2, 5, 13):  # an observation, a camera, a point
        bad = lines.copy()
        bad[ln - 1] = bad[ln - 1].replace(bad[ln - 1].split()[-1], token)
        with pytest.raises(ParseError, match=rf"p.txt:{ln}: .*not finite"):
            read_bal(_bal(tmp_path, "\n".join(bad) + "\n"))


def test_bundler_refuses_non_finite_observations_with_file_line(tmp_path, balb):
    L = _bundler_lines(balb)
    views = L[29].split()
    views[3] = "nan"  # x of the first view
    L[29] = " ".join(views)
    (tmp_path / "b.out").write_text("\n".join(L) + "\n")
    with pytest.raises(ParseError, match=r"b.out:30: point 0 .*not finite"):
        read_bundler(tmp_path / "b.out")


def test_bundler_writer_refuses_nan_rather_than_writing_it(tmp_path, balb):
    m = balb[1]
    xy = m.obs_xy.copy()
    xy[3, 1] = np.nan
    bad = BundlerModel(m.cameras, m.points, m.colors, m.obs_camera, m.obs_point, m.obs_key, xy)
    with pytest.raises(ValueError, match="non-finite"):
        write_bundler(tmp_path / "o.out", bad)
    assert not (tmp_path / "o.out").exists()


def _json_scene(tmp_path):
    cam = Camera(Interior(10.0, pixel_size=0.01, width=100, height=80), Exterior([1, 2, 5], [0.1, 0.2, 0.3], "omega-phi-kappa"))
    scene = Scene(["a", "b"], [cam, cam.__class__(cam.interior, Exterior([2, 2, 5], [0.1, 0.2, 0.3], "omega-phi-kappa"))],
                  [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[1, 2, 3], [4, 5, 6]], [0, 1, 1], [0, 0, 1], [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    p = tmp_path / "c.json"
    write_camera_json(p, scene)
    return p


def _edit_json(p, edit):
    doc = json.loads(p.read_text())
    edit(doc)
    p.write_text(json.dumps(doc, indent=1))
    return p


def _line_of(p, needle):
    return next(i for i, ln in enumerate(p.read_text().splitlines(), 1) if needle in ln)


def test_json_null_and_overflow_are_refused_with_file_line(tmp_path):
    p = _edit_json(_json_scene(tmp_path), lambda d: d["cameras"][0]["exterior"]["position"].__setitem__(1, None))
    with pytest.raises(ParseError, match=r"c.json:\d+: camera 0 .*position\[1\] must be a number, got null"):
        read_camera_json(p)
    p = _json_scene(tmp_path)
    p.write_text(p.read_text().replace("5.0", "1e400", 1))
    with pytest.raises(ParseError, match=rf"c.json:{_line_of(p, '1e400')}: .*not finite"):
        read_camera_json(p)
    p = _edit_json(_json_scene(tmp_path), lambda d: d["points"][1].__setitem__(0, None))
    with pytest.raises(ParseError, match=r"c.json:\d+: point 1\[0\] must be a number, got null"):
        read_camera_json(p)
    p = _edit_json(_json_scene(tmp_path), lambda d: d["observations"][2].__setitem__(3, None))
    with pytest.raises(ParseError, match=r"c.json:\d+: observation 2 .*must be a number, got null"):
        read_camera_json(p)


# -- (4) every failure a ParseError with file:line ----------------------------------------------

def test_undecodable_bal_and_json_are_parse_errors(tmp_path):
    (tmp_path / "p.txt").write_bytes(BAL_TEXT.encode() + b"\xff\xfe\n")
    with pytest.raises(ParseError, match=r"p.txt:15: not a UTF-8 text file"):
        read_bal(tmp_path / "p.txt")
    p = _json_scene(tmp_path)
    p.write_bytes(p.read_bytes().replace(b'"a"', b'"\xff"', 1))
    with pytest.raises(ParseError, match=r"c.json:\d+: not a UTF-8"):
        read_camera_json(p)


def test_json_colour_out_of_range_is_a_parse_error_and_the_cli_prints_no_traceback(tmp_path, capsys):
    p = _edit_json(_json_scene(tmp_path), lambda d: d["colors"][1].__setitem__(2, 300))
    with pytest.raises(ParseError, match=r"c.json:\d+: colour 1\[2\] must be an integer in \[0, 255\], got 300"):
        read_camera_json(p)
    rc = main(["convert", str(p), str(tmp_path / "o.json"), "--from", "json", "--to", "json"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and re.search(r"c.json:\d+: colour", err), err


def test_bundler_rotation_checked_once_with_file_line(tmp_path, balb):
    """The reader's tolerance is the conversion's: a file that reads converts."""
    L = _bundler_lines(balb)
    r = L[3].split()
    r[0] = repr(float(r[0]) * (1 + 1e-7))
    L[3] = " ".join(r)
    (tmp_path / "b.out").write_text("\n".join(L) + "\n")
    with pytest.raises(ParseError, match=r"b.out:\d+: camera 0 R is not orthonormal"):
        read_bundler(tmp_path / "b.out")


def test_bal_camera_errors_name_file_and_line(tmp_path):
    with pytest.raises(ParseError, match=r"p.txt:10: camera 0: f = -500.0 < 0"):
        read_bal(_bal(tmp_path, BAL_TEXT.replace("500.0", "-500.0")))
    model = read_bal(_bal(tmp_path))
    scene_from_bundler(model, pixel_size=0.01, width=100, height=80)


# -- (8) strict numbers -------------------------------------------------------------------------

STRANGE_NUMBERS = ["1_000", "\u0661\u0662", "\uff11\uff12", "0x10", "infinity", "1e5_0"]


@pytest.mark.parametrize("token", STRANGE_NUMBERS)
def test_opk_bundler_bal_parse_numbers_strictly(tmp_path, balb, token):
    p = tmp_path / "o.txt"
    p.write_text(f"imageName X Y Z Omega Phi Kappa\nA 1 2 3 4 5 6\nB 1 {token} 3 4 5 6\n")
    with pytest.raises(ParseError, match=r"o.txt:3: column 'Y' is not"):
        read_opk(p, format_for("pix4d"))
    L = _bundler_lines(balb)
    L[27] = L[27].replace(L[27].split()[0], token, 1)  # X of point 0
    (tmp_path / "b.out").write_text("\n".join(L) + "\n")
    with pytest.raises(ParseError, match=r"b.out:28: point 0 .*not"):
        read_bundler(tmp_path / "b.out")
    with pytest.raises(ParseError, match=r"p.txt:13: point 0 .*not"):
        read_bal(_bal(tmp_path, BAL_TEXT.replace("1.0 2.0 3.0", f"1.0 {token} 3.0")))


def test_bal_and_bundler_integers_are_strict(tmp_path, balb):
    with pytest.raises(ParseError, match=r"p.txt:2: observation 0 .*not an integer"):
        read_bal(_bal(tmp_path, BAL_TEXT.replace("0 0 1.5", "\u0660 0 1.5")))
    with pytest.raises(ParseError, match=r"p.txt:1: .*not an integer"):
        read_bal(_bal(tmp_path, BAL_TEXT.replace("1 2 2", "1 2 2_0", 1)))


@pytest.mark.parametrize("index", [0.7, 1.0, True, -1, 2])
def test_json_camera_index_must_be_an_integer_in_range(tmp_path, index):
    p = _edit_json(_json_scene(tmp_path), lambda d: d["observations"][0].__setitem__(0, index))
    with pytest.raises(ParseError, match=r"c.json:\d+: observation 0 .*index 0 must be an integer in \[0, 1\]"):
        read_camera_json(p)


# -- (11) copies and temporaries ------------------------------------------------------------------

def test_scene_and_opk_table_copy_and_freeze_their_arrays():
    cam = Camera(Interior(10.0, pixel_size=0.01, width=100, height=80), Exterior([1, 2, 5], [0.1, 0.2, 0.3], "omega-phi-kappa"))
    pts, cols = np.zeros((2, 3)), np.ones((2, 3), np.uint8)
    oc, op, xy = np.array([0, 0]), np.array([0, 1]), np.zeros((2, 2))
    s = Scene(["a"], [cam], pts, cols, oc, op, xy)
    for a in (pts, cols, oc, op, xy):
        a[0] = 1
    assert not s.points_world.any() and (s.colors == 1).all() and not s.obs_camera.any() and s.obs_point[0] == 0
    assert not s.obs_xy_photo.any()
    for a in (s.points_world, s.colors, s.obs_camera, s.obs_point, s.obs_xy_photo):
        assert not a.flags.writeable
    pos, ang = np.zeros((1, 3)), np.zeros((1, 3))
    t = OPKTable(["a"], pos, ang, "omega-phi-kappa", "deg")
    pos[0, 0] = ang[0, 0] = 9.0
    assert t.positions[0, 0] == 0.0 == t.angles[0, 0]
    assert not t.positions.flags.writeable and not t.angles.flags.writeable


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporaries_are_named_for_the_project_and_stale_ones_cleaned(tmp_path, monkeypatch):
    target = tmp_path / "out.txt"
    stale_file = tmp_path / f".conventions-tmp-out.txt.{_dead_pid()}.abc.tmp"
    stale_dir = tmp_path / f".conventions-tmp-out.txt.{_dead_pid()}.def.tmp"
    live = tmp_path / f".conventions-tmp-out.txt.{os.getppid()}.ghi.tmp"  # a writer still running
    other = tmp_path / f".conventions-tmp-other.txt.{_dead_pid()}.jkl.tmp"
    stale_file.write_text("half")
    stale_dir.mkdir()
    (stale_dir / "images.txt").write_text("half")
    live.write_text("busy")
    other.write_text("not ours")
    seen = []
    real_replace = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (seen.append(os.path.basename(a)), real_replace(a, b)))
    atomic_write_text(target, "x\n")
    assert target.read_text() == "x\n"
    assert seen and seen[0].startswith(f".conventions-tmp-out.txt.{os.getpid()}."), seen
    assert not stale_file.exists() and not stale_dir.exists() and live.exists() and other.exists()


def test_bundler_key_beyond_int64_is_a_parse_error(tmp_path, balb):
    """Found by the deep fuzz run: a 20-digit key raised OverflowError building the key array."""
    L = _bundler_lines(balb)
    views = L[29].split()
    views[2] = "18446744073709551616"  # key of the first view
    L[29] = " ".join(views)
    (tmp_path / "b.out").write_text("\n".join(L) + "\n")
    with pytest.raises(ParseError, match=r"b.out:30: point 0 .*18446744073709551616 is outside"):
        read_bundler(tmp_path / "b.out")


def test_deeply_nested_json_is_a_parse_error_not_a_recursion_error(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{"format": "conventions.cameras",\n "points": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ParseError, match=r"c.json:2: not valid JSON: nested deeper than 32 levels"):
        read_camera_json(p)
    p.write_text('{"format": "conventions.cameras", "version": 1, "version": 1}')
    with pytest.raises(ParseError, match=r"c.json:1: not valid JSON: key 'version' repeats"):
        read_camera_json(p)
