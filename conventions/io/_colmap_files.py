"""COLMAP model files checked in full before pycolmap reads them.

pycolmap trusts the files: a binary count read past the end of a truncated file is garbage, and
its reader then allocates without bound; its text reader skips blank lines and stops a track at
the first token it cannot read. Both lose data silently or run out of memory, and neither names a
line. So every file of the model is parsed here first (binary: each count checked against the
bytes left, so memory stays bounded by the file's size; text: each line parsed in full, the
``# Number of ...`` counts COLMAP writes checked), and the model's references are checked: images
name existing cameras, every track element names an existing image and 2D point that names the
point back, and every 2D point's 3D point exists. Errors name ``file:line`` (text) or the file and
the record (binary).

Layouts: colmap/colmap ``src/colmap/scene/reconstruction_io_binary.cc`` and ``doc/format.rst``.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import ParseError, read_text
from ._numbers import parse_float, parse_int

__all__ = ["check_model"]

#: COLMAP's "no 3D point" id in images (binary uint64 max; text -1)
_NO_POINT = 2**64 - 1
_U32, _U64 = 2**32 - 1, 2**64 - 1
_POINT2D = np.dtype([("x", "<f8"), ("y", "<f8"), ("point3D_id", "<u8")])
_TRACK = np.dtype([("image_id", "<u4"), ("point2D_idx", "<u4")])
_SENSOR_TYPES = {"CAMERA": 0, "IMU": 1}


@lru_cache(maxsize=1)
def _models() -> dict:
    """COLMAP camera models: name -> (id, number of parameters), from pycolmap itself."""
    import pycolmap

    out = {}
    for model in pycolmap.CameraModelId.__members__.values():
        if int(model) >= 0:
            out[model.name] = (int(model), len(pycolmap.Camera.create_from_model_id(1, model, 1.0, 1, 1).params))
    return out


@dataclass
class _Model:
    """What the cross-checks need, with where each record is (``(path, line)``)."""

    cameras: dict = field(default_factory=dict)   # id -> where (path, line)
    images: dict = field(default_factory=dict)    # id -> (camera_id, point3D_ids array, where, where of the 2D points)
    points: dict = field(default_factory=dict)    # id -> (image_ids array, point2D_idx array, where)
    rigs: dict = field(default_factory=dict)      # id -> (camera ids, where)
    frames: dict = field(default_factory=dict)    # id -> (rig_id, {image id: camera id}, where)
    has_rigs: bool = False

    def add(self, table: dict, key: int, value, where, what: str) -> None:
        if key in table:
            raise ParseError(*where, f"{what} id {key} repeats")
        table[key] = value


def check_model(folder: Path, fmt: str) -> _Model:
    """Parse every file of the model in ``folder`` (``"text"`` or ``"binary"``); raise on any defect.

    Returns where each record is (``model.cameras[camera_id]`` is ``(file, line)``).
    """
    ext = ".txt" if fmt == "text" else ".bin"
    model = _Model()
    readers = _TEXT if fmt == "text" else _BINARY
    for name in ("rigs", "cameras", "frames", "images", "points3D"):
        path = folder / (name + ext)
        if path.exists():
            readers[name](path, model)
    # pycolmap reads a model with a rigs or frames file as one whose every image is in a frame
    model.has_rigs = (folder / f"rigs{ext}").exists() or (folder / f"frames{ext}").exists()
    _cross_check(model, folder, ext)
    return model


# -- cross references ---------------------------------------------------------------------------

def _cross_check(m: _Model, folder: Path, ext: str) -> None:
    points_file = str(folder / f"points3D{ext}")
    for rig_id, (camera_ids, where) in m.rigs.items():
        for cid in camera_ids:
            if cid not in m.cameras:
                raise ParseError(*where, f"rig {rig_id} names camera {cid}, which cameras{ext} lacks")
    in_frame: dict[int, tuple[int, int]] = {}  # image id -> (frame id, camera id the frame gives it)
    for frame_id, (rig_id, images, where) in m.frames.items():
        if rig_id not in m.rigs:
            raise ParseError(*where, f"frame {frame_id} names rig {rig_id}, which rigs{ext} lacks")
        for image_id, camera_id in images.items():
            if camera_id not in m.rigs[rig_id][0]:
                raise ParseError(*where, f"frame {frame_id}: camera {camera_id} is not a sensor of rig {rig_id}")
            if image_id in in_frame:
                raise ParseError(*where, f"frame {frame_id}: image {image_id} is in frame {in_frame[image_id][0]} too")
            in_frame[image_id] = (frame_id, camera_id)
    for image_id, (camera_id, _, where, _) in m.images.items():
        if camera_id not in m.cameras:
            raise ParseError(*where, f"image {image_id} names camera {camera_id}, which cameras{ext} lacks")
        if m.has_rigs and image_id not in in_frame:
            raise ParseError(*where, f"image {image_id} belongs to no frame of frames{ext}")
        if m.has_rigs and in_frame[image_id][1] != camera_id:
            raise ParseError(*where, f"image {image_id} has camera {camera_id}, its frame {in_frame[image_id][0]} "
                             f"says camera {in_frame[image_id][1]}")
    tracked: set[tuple[int, int]] = set()
    for point_id, (image_ids, idx, where) in m.points.items():
        for image_id, k in zip(image_ids.tolist(), idx.tolist()):
            image = m.images.get(image_id)
            if image is None:
                raise ParseError(*where, f"3D point {point_id}: track names image {image_id}, which images{ext} lacks")
            if k >= len(image[1]):
                raise ParseError(*where, f"3D point {point_id}: track names 2D point {k} of image {image_id}, "
                                 f"which has {len(image[1])}")
            if int(image[1][k]) != point_id:
                raise ParseError(*where, f"3D point {point_id}: track names 2D point {k} of image {image_id}, "
                                 f"which belongs to 3D point {_id_text(int(image[1][k]))}")
            if (image_id, k) in tracked:
                raise ParseError(*where, f"3D point {point_id}: 2D point {k} of image {image_id} is in two tracks")
            tracked.add((image_id, k))
    for image_id, (_, point3D_ids, _, where) in m.images.items():
        for k, pid in enumerate(point3D_ids.tolist()):
            if pid != _NO_POINT and pid not in m.points:
                raise ParseError(*where, f"image {image_id}: 2D point {k} names 3D point {pid}, which {points_file} lacks")
            if pid != _NO_POINT and (image_id, k) not in tracked:
                raise ParseError(*where, f"image {image_id}: 2D point {k} names 3D point {pid}, whose track omits it")


def _id_text(pid: int) -> str:
    return "none (-1)" if pid == _NO_POINT else str(pid)


# -- text ---------------------------------------------------------------------------------------

def _text_lines(path: Path) -> list[str]:
    return read_text(path).split("\n")


def _declared(lines: list[str], what: str) -> tuple[int, int] | None:
    """``(count, line)`` of COLMAP's ``# Number of <what>: N`` header comment, if the file has one."""
    pattern = re.compile(rf"#\s*Number of {what}:\s*([0-9]+)\b", re.ASCII)
    for i, line in enumerate(lines[:10]):
        m = pattern.match(line.strip())
        if m:
            return int(m.group(1)), i + 1
    return None


def _check_count(path: Path, lines: list[str], what: str, found: int) -> None:
    declared = _declared(lines, what)
    if declared is not None and declared[0] != found:
        raise ParseError(path, declared[1], f"the header declares {declared[0]} {what}, the file has {found} "
                         "(lines deleted, emptied or added?)")


def _data_lines(lines: list[str]):
    for i, line in enumerate(lines):
        text = line.strip()
        if text and not text.startswith("#"):
            yield i + 1, text.split()


def _text_cameras(path: Path, m: _Model) -> None:
    lines, models = _text_lines(path), _models()
    for ln, toks in _data_lines(lines):
        what = "camera 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]'"
        if len(toks) < 4:
            raise ParseError(path, ln, f"{what}: expected at least 4 fields, got {len(toks)}")
        cid = parse_int(toks[0], path, ln, what + " CAMERA_ID", low=0, high=_U32)
        if toks[1] not in models:
            raise ParseError(path, ln, f"{what}: unknown camera model {toks[1][:40]!r}")
        n_params = models[toks[1]][1]
        for t in toks[2:4]:
            parse_int(t, path, ln, what + " WIDTH / HEIGHT", low=1, high=_U64)
        if len(toks) - 4 != n_params:
            raise ParseError(path, ln, f"{what}: {toks[1]} takes {n_params} parameters, got {len(toks) - 4} "
                             "(pycolmap cannot read this text model)")
        for t in toks[4:]:
            parse_float(t, path, ln, what + " PARAMS")
        m.add(m.cameras, cid, (path, ln), (path, ln), "camera")
    _check_count(path, lines, "cameras", len(m.cameras))


def _text_images(path: Path, m: _Model) -> None:
    lines = _text_lines(path)
    what = "image 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'"
    i = 0
    while i < len(lines):
        text = lines[i].strip()
        i += 1
        if not text or text.startswith("#"):
            continue
        ln, toks = i, text.split()
        if len(toks) != 10:
            raise ParseError(path, ln, f"{what}: expected 10 fields, got {len(toks)}")
        image_id = parse_int(toks[0], path, ln, what + " IMAGE_ID", low=0, high=_U32)
        for t in toks[1:8]:
            parse_float(t, path, ln, what + " pose")
        camera_id = parse_int(toks[8], path, ln, what + " CAMERA_ID", low=0, high=_U32)
        if i >= len(lines):
            raise ParseError(path, ln, f"image {image_id}: the file ends before its POINTS2D line")
        pts = lines[i].split()
        i += 1
        pw = f"image {image_id}: POINTS2D '(X Y POINT3D_ID)...'"
        if len(pts) % 3:
            raise ParseError(path, i, f"{pw}: {len(pts)} fields, not a multiple of 3")
        ids = np.empty(len(pts) // 3, np.uint64)
        for k in range(len(ids)):
            parse_float(pts[3 * k], path, i, pw)
            parse_float(pts[3 * k + 1], path, i, pw)
            pid = parse_int(pts[3 * k + 2], path, i, pw + " POINT3D_ID", low=-1, high=_U64 - 1)
            ids[k] = _NO_POINT if pid == -1 else pid
        m.add(m.images, image_id, (camera_id, ids, (path, ln), (path, i)), (path, ln), "image")
    _check_count(path, lines, "images", len(m.images))


def _text_points(path: Path, m: _Model) -> None:
    lines = _text_lines(path)
    what = "3D point 'POINT3D_ID X Y Z R G B ERROR TRACK[]'"
    for ln, toks in _data_lines(lines):
        if len(toks) < 8 or (len(toks) - 8) % 2:
            raise ParseError(path, ln, f"{what}: {len(toks)} fields; the track must follow as IMAGE_ID POINT2D_IDX pairs")
        pid = parse_int(toks[0], path, ln, what + " POINT3D_ID", low=0, high=_U64 - 1)
        for t in toks[1:4] + toks[7:8]:
            parse_float(t, path, ln, what)
        for t in toks[4:7]:
            parse_int(t, path, ln, what + " R G B", low=0, high=255)
        track = [parse_int(t, path, ln, f"3D point {pid} TRACK", low=0, high=_U32) for t in toks[8:]]
        m.add(m.points, pid, (np.array(track[0::2], np.int64), np.array(track[1::2], np.int64), (path, ln)), (path, ln), "3D point")
    _check_count(path, lines, "points", len(m.points))


def _sensor(tok_type: str, tok_id: str, path, ln, what) -> tuple[int, int]:
    if tok_type not in _SENSOR_TYPES:
        raise ParseError(path, ln, f"{what}: unknown sensor type {tok_type[:40]!r} (known: {sorted(_SENSOR_TYPES)})")
    return _SENSOR_TYPES[tok_type], parse_int(tok_id, path, ln, what + " sensor id", low=0, high=_U32)


def _text_rigs(path: Path, m: _Model) -> None:
    lines = _text_lines(path)
    what = "rig 'RIG_ID NUM_SENSORS REF_SENSOR_TYPE REF_SENSOR_ID SENSORS[]'"
    for ln, toks in _data_lines(lines):
        if len(toks) < 2:
            raise ParseError(path, ln, f"{what}: expected at least 2 fields, got {len(toks)}")
        rig_id = parse_int(toks[0], path, ln, what + " RIG_ID", low=0, high=_U32)
        n = parse_int(toks[1], path, ln, what + " NUM_SENSORS", low=0, high=len(toks))
        cams, k = [], 2
        for s in range(n):
            if k + 2 > len(toks):
                raise ParseError(path, ln, f"{what}: declares {n} sensors, the line ends at sensor {s}")
            typ, sid = _sensor(toks[k], toks[k + 1], path, ln, what)
            k += 2
            if s:
                if k >= len(toks):
                    raise ParseError(path, ln, f"{what}: sensor {s} lacks HAS_POSE")
                has_pose = parse_int(toks[k], path, ln, what + " HAS_POSE", low=0, high=1)
                k += 1
                if has_pose:
                    if k + 7 > len(toks):
                        raise ParseError(path, ln, f"{what}: sensor {s} pose needs 7 numbers")
                    for t in toks[k:k + 7]:
                        parse_float(t, path, ln, what + " sensor pose")
                    k += 7
            if typ == 0:
                cams.append(sid)
        if k != len(toks):
            raise ParseError(path, ln, f"{what}: {len(toks) - k} field(s) after the {n} sensors it declares")
        m.add(m.rigs, rig_id, (cams, (path, ln)), (path, ln), "rig")
    _check_count(path, lines, "rigs", len(m.rigs))


def _text_frames(path: Path, m: _Model) -> None:
    lines = _text_lines(path)
    what = "frame 'FRAME_ID RIG_ID QW QX QY QZ TX TY TZ NUM_DATA_IDS DATA_IDS[]'"
    for ln, toks in _data_lines(lines):
        if len(toks) < 10:
            raise ParseError(path, ln, f"{what}: expected at least 10 fields, got {len(toks)}")
        frame_id = parse_int(toks[0], path, ln, what + " FRAME_ID", low=0, high=_U32)
        rig_id = parse_int(toks[1], path, ln, what + " RIG_ID", low=0, high=_U32)
        for t in toks[2:9]:
            parse_float(t, path, ln, what + " pose")
        n = parse_int(toks[9], path, ln, what + " NUM_DATA_IDS", low=0, high=_U32)
        if len(toks) != 10 + 3 * n:
            raise ParseError(path, ln, f"{what}: declares {n} data ids = {10 + 3 * n} fields, got {len(toks)}")
        images = {}
        for k in range(n):
            typ, sensor_id = _sensor(toks[10 + 3 * k], toks[11 + 3 * k], path, ln, what)
            data_id = parse_int(toks[12 + 3 * k], path, ln, what + " DATA_ID", low=0, high=_U64)
            if typ == 0:
                if data_id in images:
                    raise ParseError(path, ln, f"frame {frame_id}: image {data_id} listed twice")
                images[data_id] = sensor_id
        m.add(m.frames, frame_id, (rig_id, images, (path, ln)), (path, ln), "frame")
    _check_count(path, lines, "frames", len(m.frames))


_TEXT = {"cameras": _text_cameras, "images": _text_images, "points3D": _text_points, "rigs": _text_rigs, "frames": _text_frames}


# -- binary -------------------------------------------------------------------------------------

class _Bytes:
    """A cursor over a binary file; every read is checked against the bytes left."""

    def __init__(self, path: Path):
        try:
            self.data = path.read_bytes()
        except OSError as exc:
            raise ParseError(path, None, f"cannot read: {exc.strerror or exc}") from None
        self.path, self.pos = path, 0

    def take(self, n: int, what: str) -> memoryview:
        if n > len(self.data) - self.pos:
            raise ParseError(self.path, None, f"{what}: needs {n} bytes at offset {self.pos}, the file has "
                             f"{len(self.data) - self.pos} left (truncated?)")
        view = memoryview(self.data)[self.pos:self.pos + n]
        self.pos += n
        return view

    def unpack(self, fmt: str, what: str) -> tuple:
        return struct.unpack("<" + fmt, self.take(struct.calcsize("<" + fmt), what))

    def doubles(self, n: int, what: str) -> np.ndarray:
        values = np.frombuffer(self.take(8 * n, what), "<f8")
        if not np.all(np.isfinite(values)):
            raise ParseError(self.path, None, f"{what}: non-finite value {values[~np.isfinite(values)][0]!r}")
        return values

    def count(self, what: str, record_bytes: int, fmt: str = "Q") -> int:
        """A count of records of at least ``record_bytes`` each, refused when the file is too short for it."""
        (n,) = self.unpack(fmt, f"the number of {what}")
        left = len(self.data) - self.pos
        if n * record_bytes > left:
            raise ParseError(self.path, None, f"declares {n} {what} of at least {record_bytes} bytes each, but only "
                             f"{left} bytes follow (truncated or not a COLMAP file)")
        return n

    def records(self, dtype: np.dtype, n: int, what: str) -> np.ndarray:
        return np.frombuffer(self.take(n * dtype.itemsize, what), dtype)

    def end(self) -> None:
        if self.pos != len(self.data):
            raise ParseError(self.path, None, f"{len(self.data) - self.pos} bytes after the last record (offset {self.pos})")


def _bin_cameras(path: Path, m: _Model) -> None:
    b, by_id = _Bytes(path), {mid: (name, k) for name, (mid, k) in _models().items()}
    for i in range(b.count("cameras", 24)):
        cid, model_id, _, _ = b.unpack("IiQQ", f"camera {i}")
        if model_id not in by_id:
            raise ParseError(path, None, f"camera {cid}: unknown camera model id {model_id}")
        b.doubles(by_id[model_id][1], f"camera {cid} ({by_id[model_id][0]}) parameters")
        m.add(m.cameras, cid, (path, None), (path, None), "camera")
    b.end()


def _bin_images(path: Path, m: _Model) -> None:
    b = _Bytes(path)
    for i in range(b.count("images", 73)):
        (image_id,) = b.unpack("I", f"image {i}")
        b.doubles(7, f"image {image_id} pose")
        (camera_id,) = b.unpack("I", f"image {image_id} camera id")
        end = b.data.find(b"\0", b.pos)
        if end < 0:
            raise ParseError(path, None, f"image {image_id}: its name has no terminating NUL byte (truncated?)")
        name = bytes(b.take(end + 1 - b.pos, f"image {image_id} name"))[:-1]
        try:
            name.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ParseError(path, None, f"image {image_id}: its name {name[:40]!r} is not UTF-8 ({exc.reason})") from None
        n = b.count(f"2D points of image {image_id}", _POINT2D.itemsize)
        pts = b.records(_POINT2D, n, f"image {image_id} 2D points")
        if n and not np.all(np.isfinite(pts["x"]) & np.isfinite(pts["y"])):
            raise ParseError(path, None, f"image {image_id}: non-finite 2D point coordinates")
        m.add(m.images, image_id, (camera_id, pts["point3D_id"], (path, None), (path, None)), (path, None), "image")
    b.end()


def _bin_points(path: Path, m: _Model) -> None:
    b = _Bytes(path)
    for i in range(b.count("points", 51)):
        (pid,) = b.unpack("Q", f"point {i}")
        b.doubles(3, f"3D point {pid} X Y Z")
        b.take(3, f"3D point {pid} colour")
        b.doubles(1, f"3D point {pid} error")
        n = b.count(f"track elements of 3D point {pid}", _TRACK.itemsize)
        track = b.records(_TRACK, n, f"3D point {pid} track")
        m.add(m.points, pid, (track["image_id"].astype(np.int64), track["point2D_idx"].astype(np.int64), (path, None)),
              (path, None), "3D point")
    b.end()


def _bin_rigs(path: Path, m: _Model) -> None:
    b = _Bytes(path)
    for i in range(b.count("rigs", 8)):
        rig_id, n = b.unpack("II", f"rig {i}")
        if n and 8 + 9 * (n - 1) > len(b.data) - b.pos:
            raise ParseError(path, None, f"rig {rig_id} declares {n} sensors, more than the {len(b.data) - b.pos} bytes left hold")
        cams = []
        for s in range(n):
            typ, sid = b.unpack("iI", f"rig {rig_id} sensor {s}")
            if typ not in _SENSOR_TYPES.values():
                raise ParseError(path, None, f"rig {rig_id} sensor {s}: unknown sensor type {typ}")
            if s:
                (has_pose,) = b.unpack("B", f"rig {rig_id} sensor {s} has_pose")
                if has_pose > 1:
                    raise ParseError(path, None, f"rig {rig_id} sensor {s}: has_pose is {has_pose}, not 0 or 1")
                if has_pose:
                    b.doubles(7, f"rig {rig_id} sensor {s} pose")
            if typ == 0:
                cams.append(sid)
        m.add(m.rigs, rig_id, (cams, (path, None)), (path, None), "rig")
    b.end()


def _bin_frames(path: Path, m: _Model) -> None:
    b = _Bytes(path)
    data_id = np.dtype([("type", "<i4"), ("sensor_id", "<u4"), ("data_id", "<u8")])
    for i in range(b.count("frames", 68)):
        frame_id, rig_id = b.unpack("II", f"frame {i}")
        b.doubles(7, f"frame {frame_id} pose")
        n = b.count(f"data ids of frame {frame_id}", data_id.itemsize, "I")
        ids = b.records(data_id, n, f"frame {frame_id} data ids")
        if n and not np.all(np.isin(ids["type"], list(_SENSOR_TYPES.values()))):
            raise ParseError(path, None, f"frame {frame_id}: unknown sensor type in its data ids")
        cams = ids[ids["type"] == 0]
        images = dict(zip(cams["data_id"].tolist(), cams["sensor_id"].tolist()))
        if len(images) != len(cams):
            raise ParseError(path, None, f"frame {frame_id}: an image is listed twice")
        m.add(m.frames, frame_id, (rig_id, images, (path, None)), (path, None), "frame")
    b.end()


_BINARY = {"cameras": _bin_cameras, "images": _bin_images, "points3D": _bin_points, "rigs": _bin_rigs, "frames": _bin_frames}
