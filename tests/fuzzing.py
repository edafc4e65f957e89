"""Malformed input files for the loaders, and a child process to read them in.

Shared by ``tests/test_io_fuzz.py`` (a bounded, deterministic run in CI) and
``benchmarks/fuzz.py`` (long campaigns). A case is a small valid file (:func:`seed_files`)
changed by header edits, truncation and byte flips (:func:`mutants`), or a generated one: a
gripper or config TOML with the real keys and values of any type (:func:`toml_documents`), a
camera-pose JSON of any shape (:func:`pose_json`), a small random cloud for ``detect``
(:func:`clouds`). It is read by the loader its name asks for (:func:`read`) in a
:class:`Reader` child process, so that a segmentation fault or a hang is counted, not fatal. A
case passes when the loader (or ``detect``) returns or raises a NormalGraspError.
"""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import tempfile
import traceback
import zlib
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

# header tokens worth trying: limits, signs, non-numbers, the names PLY and PCD give meaning to
TOKENS = ["0", "1", "-1", "2", "3", "7", "8", "1000", "2147483647", "4294967296", "100000000000", "1e9", "nan",
          "abc", "", "x", "y", "z", "normal_x", "normal_y", "normal_z", "rgb", "rgba", "F", "U", "I", "4", "9",
          "ascii", "binary", "binary_compressed", "binary_little_endian", "binary_big_endian", "float", "double",
          "uchar", "int", "list", "vertex", "face", "property", "element", "end_header", "FIELDS", "COUNT",
          "'<f8'", "'|O'", "'<U3'", "[('a', '<f4')]", "(100000, 100000)", "(-1, 3)", "(3,)", "()", "True"]


def _ply(points, normals, binary: bool) -> bytes:
    props = "".join(f"property float {n}\n" for n in ("x", "y", "z", "nx", "ny", "nz"))
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {len(points)}\n"
            f"{props}element face 1\nproperty list uchar int vertex_indices\nend_header\n").encode()
    rows = np.hstack([points, normals]).astype("<f4")
    if binary:
        return head + rows.tobytes() + struct.pack("<B3i", 3, 0, 1, 2)
    return head + "".join(" ".join(f"{v:.6g}" for v in r) + "\n" for r in rows).encode() + b"3 0 1 2\n"


def _pcd(fields, rows, data: str) -> bytes:
    n = len(rows)
    head = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {' '.join(fields)}\nSIZE {' '.join('4' for _ in fields)}\n"
            f"TYPE {' '.join('U' if f == 'rgb' else 'F' for f in fields)}\nCOUNT {' '.join('1' for _ in fields)}\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n").encode()
    columns = [rows[:, i].astype("<u4" if f == "rgb" else "<f4") for i, f in enumerate(fields)]
    if data == "ascii":
        return head + "".join(" ".join(f"{c[i]:.6g}" if c.dtype.kind == "f" else str(c[i]) for c in columns) + "\n"
                              for i in range(n)).encode()
    if data == "binary":
        table = np.rec.fromarrays(columns, names=[f"f{i}" for i in range(len(fields))])
        return head + table.tobytes()
    raw = b"".join(c.tobytes() for c in columns)  # binary_compressed: field after field, then LZF
    packed = _lzf_literals(raw)
    return head + struct.pack("<II", len(packed), len(raw)) + packed


def _lzf_literals(raw: bytes) -> bytes:
    """LZF data that holds ``raw`` as runs of up to 32 literal bytes (valid, if not small)."""
    return b"".join(bytes([len(raw[i:i + 32]) - 1]) + raw[i:i + 32] for i in range(0, len(raw), 32))


def _png16(depth_mm: np.ndarray) -> bytes:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    h, w = depth_mm.shape
    rows = b"".join(b"\0" + depth_mm[r].astype(">u2").tobytes() for r in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def _npy(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _npz(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


GRIPPER_TOML = """# a gripper file as users write them
name = "mine"
max_opening = 0.085
pad_width = 0.02
pad_height = 0.02
finger_thickness = 0.008
finger_depth = 0.02
finger_length = 0.04
palm_size = [0.2, 0.05, 0.08]
"""

CONFIG_TOML = """seed = 3

[preprocess]
table = true
plane_iterations = 500
roi_min = [-1.0, -1.0, -0.5]
roi_max = [1.0, 1.0, 1.5]

[sampling]
samples = 200
widths = [0.03, 0.05]

[collision]
approach_axis = [0, 0, -1]
approach_cone = 0.5

[ranking]
top_k = 5
per_object = false

[gripper]
""" + GRIPPER_TOML


def seed_files() -> dict:
    """Small valid files, by name (the suffix picks the loader; ``pose`` in the name: a camera pose)."""
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.1, 0.1, (12, 3)) + [0, 0, 0.6]
    normals = rng.normal(size=(12, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = rng.integers(0, 1 << 24, 12).astype(float)[:, None]
    depth = np.full((6, 8), 0.7)
    pose = np.eye(4)
    pose[:3, 3] = [0.1, 0.2, 0.3]
    K = np.array([[50.0, 0, 4], [0, 50.0, 3], [0, 0, 1]])
    return {
        "ascii.ply": _ply(points, normals, binary=False),
        "binary.ply": _ply(points, normals, binary=True),
        "ascii.pcd": _pcd(["x", "y", "z", "normal_x", "normal_y", "normal_z"], np.hstack([points, normals]), "ascii"),
        "binary.pcd": _pcd(["x", "y", "z", "rgb"], np.hstack([points, rgb]), "binary"),
        "compressed.pcd": _pcd(["x", "y", "z", "rgb"], np.hstack([points, rgb]), "binary_compressed"),
        "cloud.xyz": "".join(" ".join(f"{v:.5f}" for v in r) + "\n" for r in np.hstack([points, normals])).encode(),
        "points.npy": _npy(points.astype(np.float32)),
        "depth.npy": _npy(depth),
        "frame.npz": _npz(depth=depth, intrinsics_matrix=K),
        "points.npz": _npz(points=points, normals=normals),
        "depth.png": _png16((depth * 1000).astype(np.uint16)),
        "pose.npy": _npy(pose),
        "pose.json": json.dumps({"camera2world": pose.tolist()}).encode(),
        "pose.txt": "".join(" ".join(map(str, r)) + "\n" for r in pose).encode(),
        "gripper.toml": GRIPPER_TOML.encode(),
        "config.toml": CONFIG_TOML.encode(),
    }


def header_length(data: bytes) -> int:
    """Bytes of the text header an edit should aim at: PLY/PCD up to the data, NPY's dict, all of a
    small text file, PNG's IHDR."""
    for end in (b"end_header\n", b"DATA ascii\n", b"DATA binary\n", b"DATA binary_compressed\n"):
        if end in data:
            return data.index(end) + len(end)
    if data.startswith(b"\x93NUMPY"):
        return min(len(data), 10 + int.from_bytes(data[8:10], "little"))
    if data.startswith(b"\x89PNG"):
        return 33
    return len(data) if len(data) < 4096 else 0


def token_edit(data: bytes, index: int, token: str) -> bytes:
    """Replace the ``index``-th token (mod their count) of the header with ``token``."""
    end = header_length(data)
    if data.startswith(b"\x89PNG"):  # width or height of IHDR, with a correct CRC so the size is read
        value = int(token) if token.lstrip("-").isdigit() else 100000
        field = 16 + 4 * (index % 2)
        ihdr = bytearray(data[12:29])
        ihdr[field - 12:field - 8] = struct.pack(">I", value % (1 << 32))
        return data[:12] + bytes(ihdr) + struct.pack(">I", zlib.crc32(bytes(ihdr))) + data[33:]
    spans = [m.span() for m in re.finditer(rb"[^\s,:{}]+", data[:end])]
    if not spans:
        return data
    a, b = spans[index % len(spans)]
    return data[:a] + token.encode() + data[b:]


def line_edit(data: bytes, index: int, how: str) -> bytes:
    """Delete or duplicate the ``index``-th header line."""
    end = header_length(data)
    lines = data[:end].split(b"\n")
    if len(lines) < 2:
        return data
    i = index % (len(lines) - 1)
    lines[i:i + 1] = [] if how == "delete" else [lines[i], lines[i]]
    return b"\n".join(lines) + data[end:]


@st.composite
def mutants(draw, seeds: dict, names=None):
    """(name, bytes): a seed file after 1 to 4 random edits."""
    name = draw(st.sampled_from(sorted(names or seeds)))
    data = seeds[name]
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["token", "token", "line", "truncate", "flip", "insert"]))
        if kind == "token":
            data = token_edit(data, draw(st.integers(0, 200)), draw(st.sampled_from(TOKENS)))
        elif kind == "line":
            data = line_edit(data, draw(st.integers(0, 50)), draw(st.sampled_from(["delete", "duplicate"])))
        elif kind == "truncate" and data:
            data = data[:draw(st.integers(0, len(data) - 1))]
        elif kind == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data = data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1:]
        elif kind == "insert":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.binary(min_size=1, max_size=16)) + data[i:]
    return name, data


# --- generated inputs: TOML documents, camera-pose JSON, small clouds for detect ----------------

def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(value), repr(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(map(_toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return json.dumps(value) if isinstance(value, str) else str(value)


def toml_text(document: dict) -> str:
    """``document`` (keys to values, a dict value a table) as TOML; strings in JSON's quoting,
    which TOML's basic strings share."""
    plain = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in document.items() if not isinstance(v, dict)]
    tables = [f"[{json.dumps(k)}]\n" + "".join(f"{json.dumps(a)} = {_toml_value(b)}\n" for a, b in v.items())
              for k, v in document.items() if isinstance(v, dict)]
    return "\n".join(plain) + "\n\n" + "\n".join(tables)


def _field_names() -> dict:
    """The config's sections and their keys, and the gripper's keys."""
    import dataclasses

    from normalgrasp.config import STAGES
    from normalgrasp.gripper import GripperGeometry

    names = {name: [f.name for f in dataclasses.fields(cls)] for name, cls in STAGES.items()}
    names["gripper"] = [f.name for f in dataclasses.fields(GripperGeometry)]
    return names


SCALARS = st.one_of(
    st.integers(-2**63, 2**63 - 1), st.sampled_from([0, 1, -1, 3, 12, 1000, 10**6, 10**9, 2**31, 2**62]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e-9, 0.001, 0.02, 0.5, 1.0, 1.5, 1e9, -0.01]),
    st.booleans(), st.text(max_size=8), st.sampled_from(["camera", "outward", "fps", "voxel", "auto", "none", "symmetry"]))
TOML_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
                           max_leaves=6)


@st.composite
def toml_documents(draw):
    """(name, bytes): a generated gripper or config TOML file, keys mostly the real ones, values of
    any type; sometimes with bytes that are not UTF-8."""
    names = _field_names()
    key = lambda known: st.sampled_from(known) | st.text(min_size=1, max_size=8)  # noqa: E731
    if draw(st.booleans()):
        name = "gripper.toml"
        document = draw(st.dictionaries(key(names["gripper"]), TOML_VALUES, max_size=9))
    else:
        name = "config.toml"
        sections = st.dictionaries(key(sorted(names)), st.just(None), max_size=4)
        document = {}
        for section in draw(sections):
            known = names.get(section, ["x"])
            document[section] = draw(st.dictionaries(key(known), TOML_VALUES, max_size=5) | TOML_VALUES)
        if draw(st.booleans()):
            document["seed"] = draw(TOML_VALUES)
    data = toml_text(document).encode()
    if draw(st.integers(0, 9)) == 0:  # bytes that are not UTF-8
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.sampled_from([b"\xff", b"\xe9", b"\xc3(", b"\x80\x80"])) + data[i:]
    return name, data


@st.composite
def pose_json(draw):
    """(name, bytes): a camera-pose JSON of any shape: a 4x4 of numbers, strings, nulls, nesting."""
    entry = st.floats(allow_nan=False) | st.integers(-10**30, 10**30) | TOML_VALUES | st.none()
    rows = st.lists(st.lists(entry, min_size=draw(st.integers(0, 5)), max_size=5), max_size=5)
    if draw(st.booleans()):  # a rigid transform, or one spoiled by a little
        from scipy.spatial.transform import Rotation

        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_rotvec(draw(st.lists(st.floats(-4, 4), min_size=3, max_size=3))).as_matrix()
        pose[:3, 3] = draw(st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3))
        i, j = draw(st.integers(0, 3)), draw(st.integers(0, 3))
        pose[i, j] += draw(st.sampled_from([0.0, 0.0, 1e-9, 1e-4, 0.1, 1.0]))
        value = pose.tolist()
    else:
        value = draw(st.one_of(rows, entry, st.lists(rows, max_size=2)))
    if draw(st.booleans()):
        value = {draw(st.sampled_from(["camera2world", "pose", ""])): value}
    return "pose.json", json.dumps(value).encode()


SHAPES = ("camera view", "table and box", "blob", "line", "one point", "uniform")


@st.composite
def clouds(draw):
    """(name, bytes): an .npz of a small random cloud for :func:`detect_file`: ``points``, maybe
    ``normals``, and the config overrides and viewpoint as JSON."""
    import io

    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(0, 600))
    shape = draw(st.sampled_from(SHAPES))
    scale = draw(st.sampled_from([1e-4, 0.05, 0.3, 1.0, 4.0, 1e4]))
    if shape == "camera view":  # a table 0.8 m in front of a camera at the origin, a box on it: a view detect accepts
        table = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), 0.8 + rng.normal(0, 0.001, n)])
        box = rng.uniform([-0.03, -0.04, 0.7], [0.03, 0.04, 0.8], (n // 2, 3))
        points = np.concatenate([table, box])
        scale = 1.0
    elif shape == "table and box":
        table = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.normal(0, 0.002, n)])
        box = rng.uniform([-0.2, -0.15, 0], [0.2, 0.15, 0.3], (n // 2, 3))
        points = np.concatenate([table, box]) * scale
    elif shape == "blob":
        points = rng.normal(0, scale, (n, 3))
    elif shape == "line":
        points = np.outer(rng.uniform(-1, 1, n), rng.normal(size=3)) * scale
    elif shape == "one point":
        points = np.tile(rng.normal(size=3), (n, 1)) * scale
    else:
        points = rng.uniform(-scale, scale, (n, 3))
    if shape != "camera view":
        points = points + draw(st.sampled_from([[0, 0, 0], [0, 0, 0.8], [0, 0, -0.8]])) * np.array([1, 1, scale])
    bad = 0.0 if shape == "camera view" else draw(st.sampled_from([0.0, 0.0, 0.01, 0.5, 1.0]))
    points[rng.random(len(points)) < bad] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e300]))
    arrays = {"points": points}
    normals = draw(st.sampled_from(["none", "none", "random", "zero", "nan", "up"]))
    if normals != "none":
        arrays["normals"] = {"random": rng.normal(size=points.shape), "zero": np.zeros(points.shape),
                             "nan": np.full(points.shape, np.nan), "up": np.tile([0.0, 0, 1], (len(points), 1))}[normals]
    config = draw(st.sampled_from([{}, {"preprocess": {"table": False}}, {"normals": {"orientation": "outward"}},
                                   {"sampling": {"samples": 50}}, {"ranking": {"per_object": True, "top_k": 2}},
                                   {"preprocess": {"table": False}, "normals": {"orientation": "outward"}}]))
    viewpoint = None if shape == "camera view" else draw(st.sampled_from([None, [0, 0, 1.0], [0, 0, -1.0], [0.5, 0.5, 0.5]]))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays, options=json.dumps({"config": config, "viewpoint": viewpoint}))
    return "detect.npz", buffer.getvalue()


def detect_file(path: str):
    """``detect`` on a cloud written by :func:`clouds` (a file of the fuzzer's own: read with NumPy)."""
    from normalgrasp import detect
    from normalgrasp.config import DetectorConfig

    with np.load(path) as data:
        options = json.loads(str(data["options"]))
        normals = data["normals"] if "normals" in data else None
        detect(data["points"], normals, DetectorConfig().replace(**options["config"]), viewpoint_world=options["viewpoint"])


def read(path: str):
    """Call the loader that ``path``'s name asks for; 'ok' or the library's error is a pass."""
    from normalgrasp.io import load_camera_pose, load_cloud, read_depth

    name = Path(path).name
    if name.startswith("detect"):
        detect_file(path)
    elif name.endswith(".toml"):
        from normalgrasp.config import load_config
        from normalgrasp.gripper import load_gripper

        (load_gripper if name.startswith("gripper") else load_config)(path)
    elif "pose" in name:
        load_camera_pose(path)
    elif name.startswith(("depth", "frame")):
        read_depth(path, intrinsics=None if name.startswith("frame") else (50, 50, 4, 3))
        load_cloud(path, intrinsics=(50, 50, 4, 3))
    else:
        load_cloud(path)


def signature(exc: BaseException) -> str:
    """Type and the innermost frame of an exception: one per distinct crash."""
    frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    where = f" at {Path(frame.filename).name}:{frame.lineno}" if frame else ""
    return f"{type(exc).__name__}{where}"


def serve(results_fd: int) -> None:
    """The child's loop: a path per line on stdin, a JSON [outcome, detail] per line on ``results_fd``."""
    import sys

    from normalgrasp.errors import NormalGraspError

    out = os.fdopen(results_fd, "w", buffering=1)
    for line in sys.stdin:
        try:
            read(line.rstrip("\n"))
            result = ["ok", ""]
        except NormalGraspError as exc:
            result = ["error", str(exc)]
        except BaseException as exc:  # what the fuzzing looks for
            result = ["crash", f"{signature(exc)}: {str(exc)[:120]}"]
        out.write(json.dumps(result) + "\n")


class Reader:
    """A child process that reads files one at a time; restarted after it dies or hangs.

    ``reader(name, data)`` -> (outcome, detail): outcome 'ok', 'error' (the library's own),
    'crash' (any other exception), 'death' (the process ended, by a signal or an exit) or 'hang'
    (no answer in ``timeout`` seconds: generous, since a reader's first file may compile a
    kernel on a loaded machine; a real hang costs that once)."""

    def __init__(self, timeout: float = 120.0):
        self.timeout = timeout
        self.folder = tempfile.TemporaryDirectory(prefix="ng-fuzz-")
        self.process = None

    def _start(self):
        import sys

        read_fd, write_fd = os.pipe()
        code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import fuzzing; fuzzing.serve({write_fd})"
        self.process = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, pass_fds=(write_fd,), text=True)
        os.close(write_fd)
        self.results = os.fdopen(read_fd, "r")

    def __call__(self, name: str, data: bytes):
        import select

        if self.process is None:
            self._start()
        path = os.path.join(self.folder.name, name)
        with open(path, "wb") as f:
            f.write(data)
        hung = False
        try:
            self.process.stdin.write(path + "\n")
            self.process.stdin.flush()
            if select.select([self.results], [], [], self.timeout)[0]:
                line = self.results.readline()  # "" at the end of the pipe: the child died
                if line:
                    return tuple(json.loads(line))
            else:
                hung = True
        except BrokenPipeError:
            pass
        self._stop(grace=0 if hung else 5.0)
        return ("hang", f"no answer in {self.timeout:g} s") if hung else ("death", f"exit code {self.code}")

    def _stop(self, grace: float = 5.0):
        try:
            self.code = self.process.wait(grace)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.code = self.process.wait()
        self.results.close()
        try:
            self.process.stdin.close()
        except BrokenPipeError:
            pass
        self.process = None

    def close(self):
        if self.process is not None:
            self.process.stdin.close()
            self._stop()
        self.folder.cleanup()
