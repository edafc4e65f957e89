"""The command line on bad input: each case's exit code, message, whether a traceback appeared, and
whether a file was written or an earlier output changed.

    python benchmarks/bad_inputs.py                      # the markdown table on stdout
    python benchmarks/bad_inputs.py -o docs/errors.md    # the table of docs/errors.md (between its markers)
    python benchmarks/bad_inputs.py --only pose          # the cases whose group or input holds this

Each case runs ``python -m normalgrasp ...`` in a fresh folder that holds a good cloud (``box.npy``,
a box on a table in the camera frame), an identity camera pose (``pose.txt``) and the outputs of an
earlier run (``g.json``, ``v.html``, ``v.png``: a few bytes each), plus the case's own files. A case
is clean when stderr holds one line and no traceback, the exit code is the one documented for it
(README: 2 input, 3 configuration or flag, 4 missing optional package, 5 no grasp found), and no
file was written or changed (a "no grasp found" run writes its outputs: that is its result). Exits 1
when a case is not clean.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import fuzzing  # noqa: E402

EARLIER = {"g.json": b'{"earlier": true}\n', "v.html": b"<p>earlier</p>\n", "v.png": b"earlier png\n"}
GRIPPER = fuzzing.GRIPPER_TOML


def box_cloud(world: bool = False, normals: str = "out", scale: float = 1.0) -> bytes:
    """A 5 x 7 x 10 cm box on a table, 3 mm spacing, with normals: in the camera frame (camera at
    the origin, 0.6 m above the table), or in the world frame (the table at z = 0)."""
    from normalgrasp import scenes

    points, n = scenes.box_on_table(spacing=0.003)
    if not world:
        points = points - [0.5, 0.0, 0.6]
    if normals == "in":
        n = -n
    return fuzzing._npy(np.concatenate([points * scale, n], axis=1) if normals else points * scale)


def sphere() -> bytes:
    d = np.random.default_rng(0).normal(size=(5000, 3))
    return fuzzing._npy(0.3 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0, 0, 1.0])


def plane() -> bytes:
    from normalgrasp import scenes

    return fuzzing._npy(scenes.plane_surface(0.4, 0.004)[0] - [0.5, 0.0, 0.6])


def npy_header(header: str, body: bytes = b"") -> bytes:
    header = header.ljust(117) + "\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + body


def ply(declared: int, held: int, binary: bool = True) -> bytes:
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {declared}\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n").encode()
    return head + (np.full((held, 3), 0.5, "<f4").tobytes() if binary else b"0.5 0.5 0.5\n" * held)


def pcd(fields: str, count: str = None, data: str = "ascii", body: bytes = b"") -> bytes:
    n = len(fields.split())
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {' '.join(['4'] * n)}\nTYPE {' '.join(['F'] * n)}\n"
            f"COUNT {count or ' '.join(['1'] * n)}\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA {data}\n").encode() + body


def png_header(width: int, height: int, bits: int = 16, colour: int = 0) -> bytes:
    import struct
    import zlib

    data = bytearray(fuzzing._png16(np.full((4, 4), 700, np.uint16)))
    ihdr = bytearray(data[12:29])
    ihdr[4:14] = struct.pack(">IIBB", width, height, bits, colour)
    return bytes(data[:12] + ihdr + struct.pack(">I", zlib.crc32(bytes(ihdr))) + data[33:])


def pickled_code() -> bytes:
    import io

    class RunsCode:
        def __reduce__(self):
            return (os.system, ("touch ran-code",))

    payload = np.empty((), dtype=object)
    payload[()] = {"depth": RunsCode()}
    buffer = io.BytesIO()
    np.save(buffer, payload, allow_pickle=True)
    return buffer.getvalue()


def bad_crc_npz() -> bytes:
    data = bytearray(fuzzing._npz(points=np.ones((5, 3))))
    data[data.index(b"\x93NUMPY") + 130] ^= 0xFF
    return bytes(data)


def depth_dict(**values) -> bytes:
    return fuzzing._npz(depth=np.full((48, 64), 0.8, np.float32), **values)


def scaled_pose() -> bytes:
    return "".join(" ".join(map(str, row)) + "\n" for row in (np.diag([2.0, 2.0, 2.0, 1.0]))).encode()


DETECT = ["detect", "box.npy", "-o", "g.json", "--quiet"]
# (group, what the case is, its files, the arguments, the documented exit code)
CASES = [
    ("cloud file", "empty XYZ", {"c.xyz": b""}, ["detect", "c.xyz", "-o", "g.json"], 2),
    ("cloud file", "XYZ with every point NaN", {"c.xyz": b"nan nan nan\nnan nan nan\n"}, ["detect", "c.xyz", "-o", "g.json"], 2),
    ("cloud file", "XYZ with two columns", {"c.xyz": b"1 2\n3 4\n"}, ["detect", "c.xyz", "-o", "g.json"], 2),
    ("cloud file", "XYZ of words", {"c.xyz": b"a b c\n"}, ["detect", "c.xyz", "-o", "g.json"], 2),
    ("cloud file", "XYZ with bytes that are not UTF-8", {"c.xyz": b"0.1 0.2 \xff\n"}, ["detect", "c.xyz", "-o", "g.json"], 2),
    ("cloud file", "binary PLY cut short", {"c.ply": ply(100, 60)}, ["detect", "c.ply", "-o", "g.json"], 2),
    ("cloud file", "ascii PLY whose header claims more vertices", {"c.ply": ply(100, 60, binary=False)},
     ["detect", "c.ply", "-o", "g.json"], 2),
    ("cloud file", "PLY header claiming 2^31-1 vertices", {"c.ply": ply(2**31 - 1, 10)}, ["detect", "c.ply", "-o", "g.json"], 2),
    ("cloud file", "PLY without z", {"c.ply": ply(3, 3).replace(b"property float z\n", b"")},
     ["detect", "c.ply", "-o", "g.json"], 2),
    ("cloud file", "PCD with x y z normal_x (killed Open3D's reader)",
     {"c.pcd": pcd("x y z normal_x", body=b"0.1 0.2 0.6 1\n" * 3)}, ["detect", "c.pcd", "-o", "g.json"], 2),
    ("cloud file", "binary_compressed PCD with a huge COUNT",
     {"c.pcd": pcd("x y z", count="1 1 100000000", data="binary_compressed", body=bytes(16))},
     ["detect", "c.pcd", "-o", "g.json"], 2),
    ("cloud file", "binary PCD cut short", {"c.pcd": pcd("x y z", data="binary", body=bytes(30))},
     ["detect", "c.pcd", "-o", "g.json"], 2),
    ("cloud file", "NPY whose pickle would run code", {"f.npy": pickled_code()}, ["detect", "f.npy", "-o", "g.json"], 2),
    ("cloud file", "NPY of strings", {"c.npy": fuzzing._npy(np.array([["a", "b", "c"]]))}, ["detect", "c.npy", "-o", "g.json"], 2),
    ("cloud file", "NPY with a cut header",
     {"c.npy": npy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (5, 3), ")[:40]},
     ["detect", "c.npy", "-o", "g.json"], 2),
    ("cloud file", "NPY header claiming 10^11 points",
     {"c.npy": npy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }")},
     ["detect", "c.npy", "-o", "g.json"], 2),
    ("cloud file", "NPZ that is not a zip", {"c.npz": b"PK\x03\x04 not a zip"}, ["detect", "c.npz", "-o", "g.json"], 2),
    ("cloud file", "NPZ with a bad CRC", {"c.npz": bad_crc_npz()}, ["detect", "c.npz", "-o", "g.json"], 2),
    ("cloud file", "depth PNG whose header claims 100000 x 100000 pixels", {"d.png": png_header(100000, 100000)},
     ["detect", "d.png", "--intrinsics", "500", "500", "2", "2", "-o", "g.json"], 2),
    ("cloud file", "8-bit colour PNG as depth", {"d.png": png_header(4, 4, 8, 2)},
     ["detect", "d.png", "--intrinsics", "500", "500", "2", "2", "-o", "g.json"], 2),
    ("cloud file", "depth image without intrinsics", {"d.npy": fuzzing._npy(np.full((48, 64), 0.8))},
     ["detect", "d.npy", "-o", "g.json"], 2),
    ("cloud file", "depth dict whose intrinsics are a string", {"f.npz": depth_dict(intrinsics_matrix=np.array("fx=50"))},
     ["detect", "f.npz", "-o", "g.json"], 2),
    ("cloud file", "unknown suffix", {"c.abc": b"1 2 3\n"}, ["detect", "c.abc", "-o", "g.json"], 2),
    ("cloud file", "input file missing", {}, ["detect", "none.ply", "-o", "g.json"], 2),
    ("cloud file", "a cloud over --max-points", {}, [*DETECT, "--max-points", "1000"], 2),
    ("cloud content", "millimetre cloud without --units mm", {"mm.npy": box_cloud(scale=1000.0)},
     ["detect", "mm.npy", "-o", "g.json"], 2),
    ("cloud content", "a sphere: no table plane", {"s.npy": sphere()}, ["detect", "s.npy", "-o", "g.json"], 2),
    ("cloud content", "a table and no object", {"p.npy": plane()}, ["detect", "p.npy", "-o", "g.json", "--quiet"], 5),
    ("cloud content", "world-frame cloud without a camera pose or viewpoint", {"w.npy": box_cloud(world=True, normals=None)},
     ["detect", "w.npy", "-o", "g.json", "--quiet"], 2),
    ("cloud content", "input normals pointing inwards", {"in.npy": box_cloud(normals="in")},
     ["detect", "in.npy", "-o", "g.json", "--quiet"], 2),
    ("camera pose", "pose JSON holding a string", {"p.json": b'{"camera2world": "identity"}'},
     [*DETECT, "--camera-pose", "p.json"], 2),
    ("camera pose", "pose text of 3 x 3", {"p.txt": b"1 0 0\n0 1 0\n0 0 1\n"}, [*DETECT, "--camera-pose", "p.txt"], 2),
    ("camera pose", "pose that is not rigid (scaled)", {"p.txt": scaled_pose()}, [*DETECT, "--camera-pose", "p.txt"], 2),
    ("camera pose", "pose JSON that is not JSON", {"p.json": b"{camera2world: [1, 0"}, [*DETECT, "--camera-pose", "p.json"], 2),
    ("camera pose", "pose file missing", {}, [*DETECT, "--camera-pose", "none.txt"], 2),
    ("camera pose", "pose 10^200 m away", {"p.txt": b"1 0 0 1e200\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"},
     [*DETECT, "--camera-pose", "p.txt"], 2),
    ("cloud content", "a point at 10^300 m", {"far.xyz": b"0.1 0.1 0.6\n" * 20 + b"1e300 0 0\n"},
     ["detect", "far.xyz", "-o", "g.json"], 2),
    ("config", 'seed = "abc"', {"c.toml": b'seed = "abc"\n'}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "seed = -1", {"c.toml": b"seed = -1\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "samples = 100.5", {"c.toml": b"[sampling]\nsamples = 100.5\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "a section that is not a table", {"c.toml": b"ranking = 3\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "bytes that are not UTF-8", {"c.toml": b"[ranking]\ntop_k = 3  # \xff\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "not TOML", {"c.toml": b"[ranking\ntop_k = 3\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "unknown key", {"c.toml": b"[ranking]\ntop_kk = 3\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "unknown section", {"c.toml": b"[rankin]\ntop_k = 3\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "top_k = 2.5", {"c.toml": b"[ranking]\ntop_k = 2.5\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", 'table = "no"', {"c.toml": b'[preprocess]\ntable = "no"\n'}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "plane_iterations = 10^9", {"c.toml": b"[preprocess]\nplane_iterations = 1000000000\n"},
     [*DETECT, "--config", "c.toml"], 3),
    ("config", "rotations = 10^8", {"c.toml": b"[sampling]\nrotations = 100000000\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "samples = 10^9", {"c.toml": b"[sampling]\nsamples = 1000000000\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "max_nn = 10^7", {"c.toml": b"[normals]\nmax_nn = 10000000\n"}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "rotations = 360 (65 million candidates)", {"c.toml": b"[sampling]\nrotations = 360\n"},
     [*DETECT, "--config", "c.toml"], 3),
    ("config", "a 2 MB config file", {"c.toml": b"# padding\n" * 200_000}, [*DETECT, "--config", "c.toml"], 3),
    ("config", "config file missing", {}, [*DETECT, "--config", "none.toml"], 3),
    ("gripper", "gripper file with missing fields", {"g.toml": b"max_opening = 0.085\npad_width = 0.02\n"},
     [*DETECT, "--gripper", "g.toml"], 3),
    ("gripper", 'palm_size = "big"', {"g.toml": GRIPPER.replace("[0.2, 0.05, 0.08]", '"big"').encode()},
     [*DETECT, "--gripper", "g.toml"], 3),
    ("gripper", "negative max_opening", {"g.toml": GRIPPER.replace("max_opening = 0.085", "max_opening = -0.1").encode()},
     [*DETECT, "--gripper", "g.toml"], 3),
    ("gripper", "max_opening = 10 (millimetres?)", {"g.toml": GRIPPER.replace("max_opening = 0.085", "max_opening = 85").encode()},
     [*DETECT, "--gripper", "g.toml"], 3),
    ("gripper", "unknown preset", {}, [*DETECT, "--gripper", "robotiq"], 3),
    ("flag", "--top 0", {}, [*DETECT, "--top", "0"], 3),
    ("flag", "--top x", {}, [*DETECT, "--top", "x"], 3),
    ("flag", "--seed -1", {}, [*DETECT, "--seed", "-1"], 3),
    ("flag", "--samples 0", {}, [*DETECT, "--samples", "0"], 3),
    ("flag", "--samples 10^7", {}, [*DETECT, "--samples", "10000000"], 3),
    ("flag", "--intrinsics with three numbers", {}, [*DETECT, "--intrinsics", "1", "2", "3"], 3),
    ("flag", "--format xml", {}, [*DETECT, "--format", "xml"], 3),
    ("flag", "--units cm", {}, [*DETECT, "--units", "cm"], 3),
    ("flag", "--approach-cone with NaN", {}, [*DETECT, "--approach-cone", "0", "0", "-1", "nan"], 3),
    ("flag", "--max-points 0", {}, [*DETECT, "--max-points", "0"], 3),
    ("flag", "an unknown flag", {}, [*DETECT, "--topk", "3"], 3),
    ("flag", "no subcommand", {}, [], 3),
    ("output", "-o naming the input", {}, ["detect", "box.npy", "--format", "graspnet", "-o", "box.npy"], 2),
    ("output", "-o naming the input, spelled another way", {}, ["detect", "box.npy", "--format", "graspnet", "-o", "./box.npy"], 2),
    ("output", "-o a directory", {"out/.keep": b""}, ["detect", "box.npy", "-o", "out"], 2),
    ("output", "-o under a file", {}, ["detect", "box.npy", "-o", "pose.txt/g.json"], 2),
    ("output", "--format graspnet -o x.json", {}, ["detect", "box.npy", "--format", "graspnet", "-o", "g.json"], 2),
    ("output", "--png onto a directory, beside an earlier g.json", {"out/.keep": b""},
     [*DETECT, "--html", "v.html", "--png", "out"], 2),
    ("output", "--html under a file, beside an earlier g.json", {}, [*DETECT, "--html", "pose.txt/v.html"], 2),
    ("output", "--html naming the camera pose", {}, [*DETECT, "--camera-pose", "pose.txt", "--html", "pose.txt"], 2),
    ("output", "-o and --html naming one file", {}, ["detect", "box.npy", "-o", "v.json", "--html", "v.json", "--quiet"], 2),
    ("output", "-o a socket", {"@sock": b""}, ["detect", "box.npy", "-o", "sock"], 2),
    ("fuse", "--voxel 1e-9", {"d.npy": fuzzing._npy(np.full((48, 64), 0.8))},
     ["fuse", "d.npy", "--poses", "pose.txt", "--intrinsics", "50", "50", "32", "24", "--voxel", "1e-9", "-o", "f.ply"], 3),
    ("fuse", "one pose for two frames", {"d.npy": fuzzing._npy(np.full((48, 64), 0.8))},
     ["fuse", "d.npy", "d.npy", "--poses", "pose.txt", "--intrinsics", "50", "50", "32", "24", "-o", "f.ply"], 3),
    ("fuse", "frames with no valid depth", {"d.npy": fuzzing._npy(np.zeros((48, 64)))},
     ["fuse", "d.npy", "--poses", "pose.txt", "--intrinsics", "50", "50", "32", "24", "-o", "f.ply"], 2),
    ("view", "grasps file that is not JSON", {"x.json": b"not json"}, ["view", "x.json", "-o", "v.html"], 2),
    ("view", "JSON without grasps", {"x.json": b'{"a": 1}'}, ["view", "x.json", "-o", "v.html"], 2),
    ("demo", "demo --seed -1", {}, ["demo", "--seed", "-1", "-o", "demo"], 3),
]


def setup(folder: Path, files: dict) -> None:
    import socket

    (folder / "box.npy").write_bytes(BOX)
    (folder / "pose.txt").write_text("".join(" ".join(map(str, r)) + "\n" for r in np.eye(4)))
    for name, data in EARLIER.items():
        (folder / name).write_bytes(data)
    for name, data in files.items():
        path = folder / name.lstrip("@")
        path.parent.mkdir(parents=True, exist_ok=True)
        if name.startswith("@"):  # a listening Unix socket
            SOCKETS.append(socket.socket(socket.AF_UNIX))
            SOCKETS[-1].bind(str(path))
        else:
            path.write_bytes(data)


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*")) if not p.is_dir()}


def run_case(case, timeout: float) -> dict:
    group, what, files, argv, expected = case
    with tempfile.TemporaryDirectory(prefix="ng-bad-") as tmp:
        folder = Path(tmp)
        setup(folder, files)
        before = snapshot(folder)
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
        start = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "normalgrasp", *argv], cwd=folder, env=env, capture_output=True,
                                  text=True, timeout=timeout)
            code, stderr = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired:
            code, stderr = "hang", f"no exit in {timeout:g} s"
        seconds = time.perf_counter() - start
        after = snapshot(folder)
        for s in SOCKETS:
            s.close()
        SOCKETS.clear()
    lines = stderr.strip().splitlines()
    written = sorted(set(after) - set(before))
    changed = sorted(n for n in before if n in after and after[n] != before[n]) + sorted(set(before) - set(after))
    result_written = expected == 5 and written == [] and changed == ["g.json"]  # "no grasp": its result is written
    clean = (code == expected and len(lines) == 1 and "Traceback" not in stderr
             and (result_written or not (written or changed)))
    return {"group": group, "what": what, "command": "normalgrasp " + " ".join(argv), "code": code,
            "expected": expected, "message": lines[-1] if lines else "", "lines": len(lines),
            "traceback": "Traceback" in stderr, "written": written, "changed": changed, "clean": clean,
            "seconds": round(seconds, 2)}


def table(results) -> str:
    def cell(text):
        return str(text).replace("|", "\\|").replace("\n", " ")

    rows = ["| # | group | case | command | exit | stderr (one line) | traceback | written / changed | clean |",
            "|---|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(results, 1):
        files = ", ".join([f"+{n}" for n in r["written"]] + [f"~{n}" for n in r["changed"]]) or "nothing"
        code = r["code"] if r["code"] == r["expected"] else f"{r['code']} (documented: {r['expected']})"
        message = r["message"] if r["lines"] <= 1 else f"{r['message']} ({r['lines']} lines)"
        rows.append(f"| {i} | {r['group']} | {cell(r['what'])} | `{cell(r['command'])}` | {code} | {cell(message)} | "
                    f"{'yes' if r['traceback'] else 'no'} | {files} | {'yes' if r['clean'] else '**no**'} |")
    return "\n".join(rows) + "\n"


SOCKETS = []
BOX = b""


def main(argv=None) -> int:
    global BOX
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=None, help="write the table here (default: stdout)")
    parser.add_argument("--only", default=None, help="the cases whose group or description holds this")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds before a case counts as a hang")
    parser.add_argument("--json", type=Path, default=None, help="also write every case's result as JSON here")
    args = parser.parse_args(argv)
    BOX = box_cloud()
    cases = [c for c in CASES if args.only is None or args.only in c[0] or args.only in c[1]]
    start = time.perf_counter()
    results = []
    for case in cases:
        results.append(run_case(case, args.timeout))
        r = results[-1]
        print(f"  {'clean' if r['clean'] else 'NOT CLEAN'}  {r['code']}  {r['what']}: {r['message'][:120]}", file=sys.stderr)
    text = table(results)
    clean = sum(r["clean"] for r in results)
    summary = f"{len(results)} cases, {clean} clean, {len(results) - clean} not.\n"
    if args.output is None:
        sys.stdout.write(text + "\n" + summary)
    else:
        write_table(args.output, text + "\n" + summary)
    print(f"{summary.rstrip('.' + chr(10))} ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0 if clean == len(results) else 1


BEGIN, END = "<!-- bad_inputs.py: begin -->\n", "<!-- bad_inputs.py: end -->\n"


def write_table(path: Path, text: str) -> None:
    """The table into ``path``: between its BEGIN and END markers when it has them (the prose
    around them kept), else as the whole file."""
    old = path.read_text() if path.is_file() else ""
    if BEGIN in old and END in old:
        text = old[:old.index(BEGIN) + len(BEGIN)] + text + old[old.index(END):]
    path.write_text(text)


if __name__ == "__main__":
    sys.exit(main())
