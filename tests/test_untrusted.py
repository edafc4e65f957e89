"""Malformed files of the shapes issue 14's fuzzing found: each ends in one InputError line.

The shapes that killed the process inside Open3D are read in a child process (``fuzzing.Reader``),
so that a regression fails the test instead of ending the test run."""

import struct
import zipfile
import zlib

import numpy as np
import pytest

import fuzzing
from conftest import REAL, needs_shared
from test_cli import check_fails, run

from normalgrasp import untrusted
from normalgrasp.errors import InputError
from normalgrasp.io import load_camera_pose, load_cloud


@pytest.fixture(scope="module")
def reader():
    reader = fuzzing.Reader()
    yield reader
    reader.close()


def pcd_text(fields="x y z", size=None, kind=None, count=None, width=3, height=1, points=None, data="ascii"):
    n = len(fields.split())
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {size or ' '.join(['4'] * n)}\nTYPE {kind or ' '.join(['F'] * n)}\n"
            f"COUNT {count or ' '.join(['1'] * n)}\nWIDTH {width}\nHEIGHT {height}\nPOINTS {points or width * height}\n"
            f"DATA {data}\n").encode()


ROWS = b"0.1 0.2 0.6 1 0 0\n0.2 0.1 0.6 0 1 0\n0.1 0.1 0.7 0 0 1\n"


@pytest.mark.parametrize("name,data,words", [
    # killed the process in Open3D's reader (segmentation fault)
    ("normal.pcd", pcd_text("x y z normal_x") + b"0.1 0.2 0.6 1\n0.2 0.1 0.6 1\n0.1 0.1 0.7 1\n", ("normal_y", "all three")),
    ("count.pcd", pcd_text("x y z", count="1 1 100000000", data="binary_compressed") + struct.pack("<II", 8, 36) + bytes(8),
     ("COUNT",)),
    ("count2.pcd", pcd_text("x y z f", count="1 1 1 1000000", data="binary_compressed")
     + struct.pack("<II", 8, 12000036) + bytes(8), ("unpack",)),
    # hung or crashed
    ("nonascii.pcd", pcd_text("x y z normal_x normal_y normal_z").replace(b"normal_x", b"n\xbc\xa9x") + ROWS, ("ASCII",)),
    ("lengths.pcd", pcd_text("x y z", size="4 4") + ROWS, ("FIELDS, SIZE, TYPE and COUNT",)),
    ("organized.pcd", pcd_text("x y z", width=2, height=2, points=3) + ROWS, ("WIDTH x HEIGHT",)),
    ("type.pcd", pcd_text("x y z", kind="F F Q") + ROWS, ("TYPE Q",)),
    ("noz.pcd", pcd_text("x y w") + ROWS, ("lack x, y or z",)),
    ("short.pcd", pcd_text("x y z", width=5) + ROWS, ("truncated",)),
    ("columns.pcd", pcd_text("x y z") + ROWS, ("3 rows of 6 numbers",)),
    ("binary.pcd", pcd_text("x y z", data="binary") + bytes(30), ("truncated", "36 bytes")),
    ("packed.pcd", pcd_text("x y z", data="binary_compressed") + struct.pack("<II", 100, 36) + bytes(8), ("truncated",)),
    ("lzf.pcd", pcd_text("x y z", data="binary_compressed") + struct.pack("<II", 2, 36) + bytes([0x20, 0x05]), ("corrupt",)),
    ("huge.pcd", pcd_text("x y z", width=10**11) + ROWS, ("limit of 50000000",)),
])
def test_malformed_pcd_is_refused_in_one_line(reader, name, data, words):
    outcome, message = reader(name, data)
    assert outcome == "error", (outcome, message)
    for w in words:
        assert w in message, message


def test_pcd_reader_agrees_with_open3d_on_every_encoding(tmp_path, rng):
    import open3d as o3d

    points = rng.uniform(-1, 1, (500, 3))
    points[::7] = np.nan  # organized clouds keep their NaN rows
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.normals = o3d.utility.Vector3dVector(rng.normal(size=(500, 3)))
    pcd.colors = o3d.utility.Vector3dVector(rng.integers(0, 256, (500, 3)) / 255)
    for ascii_, compressed in ((True, False), (False, False), (False, True)):
        path = tmp_path / f"c{ascii_}{compressed}.pcd"
        o3d.io.write_point_cloud(str(path), pcd, write_ascii=ascii_, compressed=compressed)
        got, normals, colors = untrusted.read_pcd(path)
        want = o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
        np.testing.assert_array_equal(got, np.asarray(want.points))
        np.testing.assert_allclose(normals, np.asarray(want.normals), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(colors, np.asarray(want.colors))


@needs_shared
@pytest.mark.parametrize("name", ["pcl/table_scene_mug_stereo_textured.pcd", "pcl/milk_color.pcd",
                                  "gpd/table_mug.pcd", "gpd/krylon.pcd"])
def test_pcd_reader_agrees_with_open3d_on_the_real_captures(name):
    import open3d as o3d

    got, normals, colors = untrusted.read_pcd(REAL / name)
    want = o3d.io.read_point_cloud(str(REAL / name), remove_nan_points=False, remove_infinite_points=False)
    np.testing.assert_array_equal(got, np.asarray(want.points))
    assert normals is None and (colors is None) == (not want.has_colors())
    if colors is not None:
        np.testing.assert_allclose(colors, np.asarray(want.colors))


def test_lzf_refuses_references_before_the_start_and_overruns():
    from normalgrasp._kernels import lzf_decompress

    out = np.zeros(8, np.uint8)
    assert lzf_decompress(np.array([2, 7, 8, 9, 0x20, 0x00], np.uint8), out) == 6  # 3 literals, copy 3 from 1 back
    assert out[:6].tolist() == [7, 8, 9, 9, 9, 9]
    assert lzf_decompress(np.array([0x20, 0x05], np.uint8), out) == -1  # a reference before the first byte
    assert lzf_decompress(np.array([9, 1], np.uint8), out) == -1  # a literal run past the input
    assert lzf_decompress(np.array([0, 1, 0xE0, 0x10, 0x00], np.uint8), out) == -1  # a copy past the output


def ply(n_header, n_rows, binary=True, faces=0):
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {n_header}\n"
            f"property float x\nproperty float y\nproperty float z\n"
            + (f"element face {faces}\nproperty list uchar int vertex_indices\n" if faces else "")
            + "end_header\n").encode()
    rows = (np.arange(3 * n_rows).reshape(-1, 3) / 10 + [0, 0, 0.5]).astype("<f4")
    body = rows.tobytes() if binary else b"".join(b"%g %g %g\n" % tuple(r) for r in rows)
    return head + body


@pytest.mark.parametrize("name,data,words", [
    ("truncated.ply", ply(10, 10)[:-5], ("truncated", "120 bytes")),
    ("claims.ply", ply(20, 10), ("truncated", "240 bytes")),
    ("ascii.ply", ply(20, 10, binary=False), ("truncated", "20 entries", "10 lines")),
    ("faces.ply", ply(10, 10, faces=1000), ("truncated",)),
    ("huge.ply", ply(2**31 - 1, 10), ("limit of 50000000",)),
    ("normals.ply", ply(3, 3).replace(b"property float z\n", b"property float z\nproperty float nx\n"), ("nx, ny, nz",)),
])
def test_lying_ply_headers_are_refused_before_open3d_reads(reader, name, data, words):
    outcome, message = reader(name, data)
    assert outcome == "error", (outcome, message)
    for w in words:
        assert w in message, message


def ascii_ply(rows: bytes, n=10, props="property float x\nproperty float y\nproperty float z\n") -> bytes:
    return f"ply\nformat ascii 1.0\nelement vertex {n}\n{props}end_header\n".encode() + rows


GOOD_ROWS = b"".join(b"%g %g %g\n" % (0.1 * i, 0.2, 0.5) for i in range(10))


@pytest.mark.parametrize("name,data,words", [  # each was read by Open3D as 10 points, made-up ones among them
    ("short.ply", ascii_ply(GOOD_ROWS.replace(b" 0.5\n", b"\n")), ("10 rows of 2 numbers", "10 of 3")),
    ("long.ply", ascii_ply(GOOD_ROWS.replace(b" 0.5\n", b" 0.5 7 7\n")), ("10 rows of 5 numbers",)),
    ("blank.ply", ascii_ply(GOOD_ROWS[:GOOD_ROWS.index(b"0.5\n") + 4] + b"\n" + GOOD_ROWS[GOOD_ROWS.index(b"0.5\n") + 4:]
                            .rsplit(b"\n", 2)[0] + b"\n"), ("9 rows of 3 numbers",)),
    ("words.ply", ascii_ply(GOOD_ROWS.replace(b"0.2", b"abc", 1)), ("not 3 numbers a row",)),
    ("one_line.ply", ascii_ply(GOOD_ROWS.replace(b"\n", b" ") + b"\n" * 10), ("truncated",)),
    ("vertex_list.ply", ply(3, 3).replace(b"property float z\n", b"property float z\nproperty list uchar float w\n")
     + bytes(12), ("list property", "'w'")),
    ("list_first.ply", ply(3, 3).replace(b"element vertex 3\n", b"element face 0\nproperty list uchar int i\n"
                                          b"element vertex 3\n"), ("before the vertex element",)),
])
def test_ply_data_that_does_not_hold_what_its_header_says_is_refused(reader, name, data, words):
    outcome, message = reader(name, data)
    assert outcome == "error", (outcome, message)
    for w in words:
        assert w in message, message


@pytest.mark.parametrize("ascii", [False, True])
def test_a_ply_written_by_open3d_reads_back_its_points_normals_and_colours(tmp_path, rng, ascii):
    import open3d as o3d

    points, normals, colors = rng.uniform(-1, 1, (500, 3)), rng.normal(size=(500, 3)), rng.integers(0, 256, (500, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.normals, pcd.colors = o3d.utility.Vector3dVector(normals), o3d.utility.Vector3dVector(colors / 255.0)
    path = tmp_path / "c.ply"
    o3d.io.write_point_cloud(str(path), pcd, write_ascii=ascii)
    cloud = load_cloud(path)
    tolerance = 1e-6 if ascii else 1e-12  # ascii holds the digits Open3D prints; normals are made unit again
    assert np.allclose(cloud.points_world, points, atol=tolerance, rtol=0)
    assert np.allclose(cloud.normals_world, normals, atol=tolerance, rtol=0)
    assert np.array_equal(np.round(cloud.colors * 255), colors)


def test_a_ply_that_holds_what_it_says_still_loads(tmp_path):
    path = tmp_path / "ok.ply"
    for binary in (True, False):
        path.write_bytes(ply(10, 10, binary=binary))
        assert np.allclose(load_cloud(path).points_world, np.arange(30).reshape(-1, 3) / 10 + [0, 0, 0.5], atol=1e-6)


def npy_with_header(header: str, data: bytes = b"") -> bytes:
    header = header.ljust(117) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + data


def npz_bytes(tmp_path, **arrays) -> bytes:
    path = tmp_path / "a.npz"
    np.savez(path, **arrays)
    return path.read_bytes()


def test_malformed_numpy_files_are_refused_in_one_line(tmp_path):
    good = npz_bytes(tmp_path, points=np.ones((5, 3)))
    crc = bytearray(good)
    crc[good.index(b"\x93NUMPY") + 130] ^= 0xFF  # a data byte: the CRC no longer matches
    cases = {
        "notzip.npz": (b"PK\x03\x04 not a zip at all", "not a readable NPZ"),
        "crc.npz": (bytes(crc), "CRC"),
        "header.npy": (npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (5, 3), ")[:40], "not a readable NumPy"),
        "tokens.npy": (npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (5, 3"), "not a readable NumPy"),
        "structured.npy": (npy_with_header("{'descr': [('a', '<f4'), ('b', '<f4')], 'fortran_order': False, 'shape': (3,), }",
                                           bytes(24)), "must hold numbers"),
        "strings.npy": (npy_with_header("{'descr': '<U3', 'fortran_order': False, 'shape': (3,), }", bytes(36)), "must hold numbers"),
        "huge.npy": (npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }"),
                     "limit of 50000000"),
        "short.npy": (npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (100, 3), }", bytes(80)), "truncated"),
        "object.npz": (npz_bytes(tmp_path, points=np.array([None, 1], dtype=object)), "pickled"),
    }
    for name, (data, words) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(InputError, match=words) as caught:
            load_cloud(path)
        assert "\n" not in str(caught.value), name


def test_a_huge_png_header_is_refused_before_decoding(tmp_path):
    data = bytearray(fuzzing._png16(np.full((4, 4), 700, np.uint16)))
    data[16:24] = struct.pack(">II", 100000, 100000)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    path = tmp_path / "huge.png"
    path.write_bytes(bytes(data))
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "--intrinsics", 500, 500, 2, 2, "-o", out), out, "10000000000 points", "limit of 50000000")
    path.write_bytes(fuzzing._png16(np.full((4, 4), 700, np.uint16))[:60])  # truncated image data
    check_fails(run("detect", path, "--intrinsics", 500, 500, 2, 2, "-o", out), out, "truncated or corrupt PNG")


def test_a_bad_camera_pose_file_is_refused_in_one_line(tmp_path):
    for name, data, words in [("p.json", b'{"camera2world": "\xff\xfe"}', "readable"),
                              ("p.json", b"[" * 100000 + b"]" * 100000, "readable"),
                              ("p.txt", b"1 0 0 0\n0 1 \xe9 0\n", "readable"),
                              ("p.npy", npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (4, 4"), "NumPy"),
                              ("p.txt", b"1 " * 2**20, "larger than")]:
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(InputError, match=words):
            load_camera_pose(path)


@pytest.mark.parametrize("name,data,words", [
    ("n.pcd", pcd_text("x y z normal_x") + b"0.1 0.2 0.6 1\n0.2 0.1 0.6 1\n0.1 0.1 0.7 1\n", ("n.pcd", "normal_y")),
    ("v.ply", ply(2**31 - 1, 10), ("v.ply", "limit")),
    ("t.ply", ply(10, 10)[:-5], ("t.ply", "truncated")),
    ("big.npy", npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }"), ("big.npy", "limit")),
    ("z.npz", b"PK\x05\x06" + bytes(18), ("z.npz", "holds keys []")),
    ("c.npz", b"PK\x03\x04" + bytes(40), ("c.npz", "NPZ")),
])
def test_cli_refuses_malformed_files_in_one_line(tmp_path, name, data, words):
    path, out = tmp_path / name, tmp_path / "g.json"
    path.write_bytes(data)
    check_fails(run("detect", path, "-o", out), out, *words)
