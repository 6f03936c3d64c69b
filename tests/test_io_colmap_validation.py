"""COLMAP models validated before pycolmap reads them: a truncated or crafted binary file fails
fast naming the file and what is wrong, within memory bounded by the file's size; a text model
that would lose data (deleted or emptied lines, junk tokens, dangling track references) is
refused with file:line."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap

import pytest

from conventions.io import ParseError
from conventions.io.colmap_model import read_colmap, write_colmap
from conventions.validation.real_data import load


@pytest.fixture(scope="module")
def balb():
    return load("balbianello", system="omega-phi-kappa")


# -- (1) COLMAP binary models -------------------------------------------------------------------

BIN_CHILD = textwrap.dedent("""\
    import resource, sys, time
    resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[2]), int(sys.argv[2])))
    from conventions.io import ParseError
    from conventions.io.colmap_model import read_colmap
    t = time.perf_counter()
    try:
        read_colmap(sys.argv[1], pixel_size=0.01)
        print("READ")
    except ParseError as exc:
        print("PARSEERROR", exc)
    print("SECONDS", time.perf_counter() - t)
""")


def _read_bin_bounded(folder, limit=3_000_000_000):
    r = subprocess.run([sys.executable, "-c", BIN_CHILD, str(folder), str(limit)], capture_output=True, text=True, timeout=120)
    return r.stdout + r.stderr


@pytest.fixture(scope="module")
def bin_model(tmp_path_factory, balb):
    out = tmp_path_factory.mktemp("bin") / "m"
    write_colmap(out, balb[2], binary=True)
    return out


@pytest.mark.parametrize("name", ["points3D.bin", "frames.bin", "images.bin", "cameras.bin", "rigs.bin"])
@pytest.mark.parametrize("cut", ["empty", "truncated"])
def test_truncated_binary_model_fails_fast_naming_the_file(tmp_path, bin_model, name, cut):
    m = tmp_path / "m"
    shutil.copytree(bin_model, m)
    data = (m / name).read_bytes()
    (m / name).write_bytes(b"" if cut == "empty" else data[: len(data) * 2 // 3])
    out = _read_bin_bounded(m)
    assert "PARSEERROR" in out and name in out, out
    assert float(out.split("SECONDS")[1]) < 5.0, out


def test_binary_count_beyond_the_file_size_is_refused_before_allocation(tmp_path, bin_model):
    m = tmp_path / "m"
    shutil.copytree(bin_model, m)
    data = bytearray((m / "points3D.bin").read_bytes())
    data[0:8] = (2**40).to_bytes(8, "little")
    (m / "points3D.bin").write_bytes(bytes(data))
    out = _read_bin_bounded(m, limit=2_000_000_000)
    assert re.search(r"PARSEERROR .*points3D.bin.*1099511627776 points", out), out


# -- (5) COLMAP text models validated ---------------------------------------------------------------

@pytest.fixture(scope="module")
def txt_model(tmp_path_factory, balb):
    out = tmp_path_factory.mktemp("txt") / "m"
    write_colmap(out, balb[2], binary=False)
    return out


def _txt_copy(tmp_path, txt_model, name, edit):
    m = tmp_path / "m"
    shutil.copytree(txt_model, m)
    lines = (m / name).read_text().splitlines()
    (m / name).write_text("\n".join(edit(lines)) + ("\n" if lines else ""))
    return m


def _first_data(lines):
    return next(i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#"))


@pytest.mark.parametrize("edit, match", [
    (lambda L: L[:_first_data(L)] + L[_first_data(L) + 1:], r"points3D.txt:3: .*declares 544 points.*has 543"),
    (lambda L: L[:_first_data(L)] + [""] + L[_first_data(L) + 1:], r"points3D.txt:3: .*declares 544 points.*has 543"),
    (lambda L: L[:_first_data(L)] + [L[_first_data(L)] + " 7 x9"] + L[_first_data(L) + 1:], r"points3D.txt:4: .*not an integer: 'x9'"),
    (lambda L: L[:_first_data(L)] + [L[_first_data(L)] + " 3"] + L[_first_data(L) + 1:], r"points3D.txt:4: .*track"),
    (lambda L: [], r"images.txt:\d+: .*names 3D point \d+, which .*points3D.txt lacks"),
])
def test_text_model_data_loss_is_refused_with_file_line(tmp_path, txt_model, edit, match):
    m = _txt_copy(tmp_path, txt_model, "points3D.txt", edit)
    with pytest.raises(ParseError, match=match):
        read_colmap(m, pixel_size=0.01)


@pytest.mark.parametrize("name, edit, match", [
    ("images.txt", lambda L: L[:4] + [L[4].replace(L[4].split()[1], "1_0", 1)] + L[5:], r"images.txt:5: .*not a number: '1_0'"),
    ("images.txt", lambda L: L[:5] + [L[5] + " 1.0"] + L[6:], r"images.txt:6: .*POINTS2D"),
    ("cameras.txt", lambda L: L[:3] + [L[3] + " 0.5"] + L[4:], r"cameras.txt:4: .*OPENCV takes 8 parameters, got 9"),
    ("cameras.txt", lambda L: L[:3] + [L[3].replace("OPENCV", "OPENCVX")] + L[4:], r"cameras.txt:4: .*camera model 'OPENCVX'"),
])
def test_text_model_errors_carry_file_line(tmp_path, txt_model, name, edit, match):
    m = _txt_copy(tmp_path, txt_model, name, edit)
    with pytest.raises(ParseError, match=match):
        read_colmap(m, pixel_size=0.01)


def test_unmodified_models_still_read_the_same(txt_model, bin_model, balb):
    for m in (txt_model, bin_model):
        s = read_colmap(m, pixel_size=balb[2].cameras[0].interior.pixel_size, system="omega-phi-kappa")
        assert (len(s), s.n_points, s.n_observations) == (5, 544, 1417)


@pytest.mark.parametrize("name, match", [
    ("rigs.txt", r"frames.txt:4: frame 1 names rig 1, which rigs.txt lacks"),
    ("frames.txt", r"images.txt:5: image 1 belongs to no frame of frames.txt"),
])
def test_rigs_and_frames_are_cross_checked(tmp_path, txt_model, name, match):
    """Found by the fuzz suite: pycolmap refused these with no file or line ('unordered_map::at')."""
    m = _txt_copy(tmp_path, txt_model, name, lambda L: [ln for ln in L if ln.startswith("#") and "Number of" not in ln])
    with pytest.raises(ParseError, match=match):
        read_colmap(m, pixel_size=0.01)


def test_binary_image_name_that_is_not_utf8_is_a_parse_error(tmp_path, bin_model):
    """Found by the deep fuzz run: pycolmap's name raised UnicodeDecodeError."""
    m = tmp_path / "m"
    shutil.copytree(bin_model, m)
    data = (m / "images.bin").read_bytes()
    k = data.index(b".jpg") if b".jpg" in data else data.index(b"\0", 8 + 4 + 56 + 4) - 1
    (m / "images.bin").write_bytes(data[:k] + b"\xa0" + data[k + 1:])
    with pytest.raises(ParseError, match=r"images.bin: image 1: its name .* is not UTF-8"):
        read_colmap(m, pixel_size=0.01)
