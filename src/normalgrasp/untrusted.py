"""Files as untrusted input: every header is checked against the file before any reader trusts it.

A malformed file ends in one :class:`~normalgrasp.errors.InputError` line, never in a traceback, a
hang, a made-up point or a crash inside a C++ reader:

* PCD (ascii, binary, binary_compressed) is parsed here, in numpy: no C++ reader sees it. It
  gives Open3D's points and colours, faster (0.019 s vs 0.036 s on PCL's 307k-point
  binary_compressed table scene, 0.030 s vs 0.053 s on GPD's 104k-point ascii table_mug).
* PLY is parsed here too (its vertex element, in numpy), once its header is checked against the
  file: a vertex line with too few or too many numbers, or a binary file cut short, is refused
  where Open3D's reader warned and returned zeros or leftovers of an earlier read.
* PNG headers are checked here (the image size, every chunk's checksum) before Open3D reads the data.
* NPY and NPZ headers are read here, and an array is refused before it is read when it is larger
  than the limits below, or larger than the file holds.

Limits (one place; raise them here when a bigger cloud is meant): :data:`MAX_POINTS` points or
pixels, :data:`MAX_BYTES` bytes of array data.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError

MAX_POINTS = 50_000_000  # points (or depth pixels) in one file
MAX_BYTES = 2 * 2**30  # bytes of array data in one file
MAX_HEADER = 64 * 2**10  # bytes of a PLY or PCD header
MAX_LZF_RATIO = 128  # LZF expands by at most ~90x (a 3-byte token stands for up to 264 bytes)

LIMIT_HINT = "the limits are normalgrasp.untrusted.MAX_POINTS and MAX_BYTES"


def check_size(path, n_points: int, n_bytes: int) -> None:
    """Refuse, before reading, a file that would hold more than the limits."""
    if n_points > MAX_POINTS:
        raise InputError(f"input '{path}' holds {n_points} points, more than the limit of {MAX_POINTS} ({LIMIT_HINT})")
    if n_bytes > MAX_BYTES:
        raise InputError(f"input '{path}' holds {n_bytes / 2**30:.1f} GiB of data, more than the limit of "
                         f"{MAX_BYTES / 2**30:g} GiB ({LIMIT_HINT})")


def _text_header(path: Path, data: bytes, last_keyword: bytes, what: str) -> tuple[list[list[str]], int]:
    """The header lines of a PLY or PCD file as lists of words, and the offset where its data starts."""
    end = -1
    offset = 0
    for line in data[:MAX_HEADER].splitlines(keepends=True):
        offset += len(line)
        if line.split()[:1] == [last_keyword]:
            end = offset
            break
    if end < 0:
        raise InputError(f"input '{path}' is not a {what} file: no '{last_keyword.decode()}' line in its first "
                         f"{MAX_HEADER // 1024} KiB")
    try:
        text = data[:end].decode("ascii")
    except UnicodeDecodeError:
        raise InputError(f"input '{path}': its {what} header holds bytes that are not ASCII") from None
    return [line.split() for line in text.splitlines() if line.strip()], end


def _count(path: Path, word: str, key: str) -> int:
    if not word.isdigit():
        raise InputError(f"input '{path}': {key} must be a non-negative integer, got '{word}'")
    return int(word)


# --- PCD -----------------------------------------------------------------------------------------

PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
             ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}
PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
NORMAL_FIELDS = ("normal_x", "normal_y", "normal_z")


def read_pcd(path) -> tuple:
    """Points ``(n, 3)``, normals ``(n, 3)`` or None and colors ``(n, 3)`` in [0, 1] or None, from a
    PCD file (ascii, binary or binary_compressed; organized clouds keep their NaN rows)."""
    path = Path(path)
    check_size(path, 0, path.stat().st_size)
    data = path.read_bytes()
    lines, start = _text_header(path, data, b"DATA", "PCD")
    header = {}
    for words in lines:
        if words[0] in PCD_KEYS:  # comments (#) and other lines are ignored, as PCL and Open3D do
            header[words[0]] = words[1:]
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "DATA"):
        if not header.get(key):
            raise InputError(f"input '{path}': the PCD header has no {key} line")
    fields = header["FIELDS"]
    counts = header.get("COUNT", ["1"] * len(fields))
    if not len(fields) == len(header["SIZE"]) == len(header["TYPE"]) == len(counts):
        raise InputError(f"input '{path}': the PCD header's FIELDS, SIZE, TYPE and COUNT differ in length "
                         f"({len(fields)}, {len(header['SIZE'])}, {len(header['TYPE'])}, {len(counts)})")
    if len(set(fields)) != len(fields):
        raise InputError(f"input '{path}': the PCD header names a field twice ({' '.join(fields)})")
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"input '{path}': the PCD fields ({' '.join(fields)}) lack x, y or z")
    if 0 < len(set(NORMAL_FIELDS) & set(fields)) < 3:
        raise InputError(f"input '{path}': the PCD fields ({' '.join(fields)}) hold some of normal_x, normal_y, "
                         f"normal_z but not all three")
    dtypes, sizes = [], []
    for name, size, kind, count in zip(fields, header["SIZE"], header["TYPE"], counts):
        size, count = _count(path, size, "SIZE"), _count(path, count, "COUNT")
        if (kind, size) not in PCD_TYPES:
            raise InputError(f"input '{path}': field '{name}' has TYPE {kind} SIZE {size}; PCD knows F 4/8, I or U 1/2/4/8")
        if count < 1 or count > 1 << 20 or (count != 1 and name in ("x", "y", "z", "rgb", "rgba") + NORMAL_FIELDS):
            raise InputError(f"input '{path}': field '{name}' has COUNT {count}")
        if name in ("rgb", "rgba") and size != 4:
            raise InputError(f"input '{path}': field '{name}' (packed colour bytes) must have SIZE 4, got {size}")
        dtypes.append(np.dtype(PCD_TYPES[kind, size]))
        sizes.append(count)
    width, height = _count(path, header["WIDTH"][0], "WIDTH"), _count(path, header["HEIGHT"][0], "HEIGHT")
    n = _count(path, header["POINTS"][0], "POINTS") if header.get("POINTS") else width * height
    if width * height != n:
        raise InputError(f"input '{path}': the PCD header says WIDTH x HEIGHT = {width} x {height} but POINTS {n}")
    if n == 0:
        raise InputError(f"input '{path}': the cloud is empty (POINTS 0)")
    row_bytes = sum(d.itemsize * c for d, c in zip(dtypes, sizes))
    check_size(path, n, n * max(row_bytes, 8 * sum(sizes)))
    kind, body = header["DATA"][0], memoryview(data)[start:]
    columns = {}  # field name -> (n,) or (n, count) array
    if kind == "ascii":
        table = _ascii_table(path, body, n, sum(sizes))
        at = 0
        for name, d, c in zip(fields, dtypes, sizes):
            values = table[:, at:at + c]
            at += c
            if name in ("rgb", "rgba"):  # packed bytes: PCL writes a float holding them, or an integer
                with np.errstate(all="ignore"):
                    values = values.astype(np.float32).view(np.uint32) if d.kind == "f" \
                        else np.nan_to_num(values).clip(0, 2**32 - 1).astype(np.uint32)
            columns[name] = values[:, 0] if c == 1 else values
    elif kind == "binary":
        if len(body) < n * row_bytes:
            raise InputError(f"input '{path}' is truncated: its PCD header says {n} points of {row_bytes} bytes "
                             f"({n * row_bytes} bytes) but {len(body)} bytes follow it")
        record = np.dtype({"names": [f"f{i}" for i in range(len(fields))],
                           "formats": [(d, (c,)) if c > 1 else d for d, c in zip(dtypes, sizes)]})
        table = np.frombuffer(body, record, count=n)
        columns = {name: table[f"f{i}"] for i, name in enumerate(fields)}
    elif kind == "binary_compressed":
        raw = _pcd_decompress(path, body, n * row_bytes)
        at = 0
        for name, d, c in zip(fields, dtypes, sizes):  # field after field
            columns[name] = np.frombuffer(raw, d, count=n * c, offset=at).reshape((n, c) if c > 1 else (n,))
            at += n * c * d.itemsize
    else:
        raise InputError(f"input '{path}': unknown PCD DATA '{kind}' (known: ascii, binary, binary_compressed)")
    points = np.stack([columns[a] for a in ("x", "y", "z")], axis=1).astype(float)
    normals = np.stack([columns[a] for a in NORMAL_FIELDS], axis=1).astype(float) if "normal_x" in columns else None
    colors = None
    for name in ("rgb", "rgba"):
        if name in columns:
            packed = np.ascontiguousarray(columns[name]).view(np.uint32)
            colors = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=1) / 255.0
    return points, normals, colors


def _ascii_table(path: Path, body, n: int, columns: int, what: str = "PCD", skip: int = 0) -> np.ndarray:
    """The ``(n, columns)`` numbers of the ``n`` rows after the first ``skip`` of an ascii PCD's or
    PLY's data, or an InputError (a blank row among them is one too few)."""
    try:
        text = bytes(body).decode("ascii")
    except UnicodeDecodeError:
        raise InputError(f"input '{path}': its ascii {what} data holds bytes that are not ASCII") from None
    rows = text.split("\n", skip + n)[skip:skip + n] if text else []
    if len(rows) < n or not rows[-1].strip():
        raise InputError(f"input '{path}' is truncated: its {what} header says {n} points but fewer rows follow it")
    try:
        table = np.loadtxt(rows, ndmin=2, dtype=float, comments=None)
    except ValueError as exc:
        raise InputError(f"input '{path}': its ascii {what} data is not {columns} numbers a row "
                         f"({str(exc).splitlines()[0][:80]})") from None
    if table.shape != (n, columns):
        raise InputError(f"input '{path}': its ascii {what} data is {table.shape[0]} rows of {table.shape[1]} numbers; "
                         f"the header says {n} of {columns}")
    return table


def _pcd_decompress(path: Path, body, size: int) -> bytes:
    """The LZF-compressed data of a binary_compressed PCD: ``size`` bytes, checked."""
    if len(body) < 8:
        raise InputError(f"input '{path}' is truncated: no compressed-size words after its PCD header")
    packed, unpacked = struct.unpack("<II", body[:8])
    if unpacked != size:
        raise InputError(f"input '{path}': its compressed PCD data unpacks to {unpacked} bytes; the header's fields "
                         f"and POINTS need {size}")
    if packed > len(body) - 8:
        raise InputError(f"input '{path}' is truncated: {packed} compressed bytes announced, {len(body) - 8} present")
    if size > MAX_LZF_RATIO * packed + 64:
        raise InputError(f"input '{path}': {packed} compressed bytes cannot unpack to {size} (LZF packs at most "
                         f"{MAX_LZF_RATIO} to 1)")
    from ._kernels import lzf_decompress

    out = np.empty(size, np.uint8)
    written = lzf_decompress(np.frombuffer(body, np.uint8, count=packed, offset=8), out)
    if written != size:
        raise InputError(f"input '{path}': its compressed PCD data is corrupt (LZF stops at byte {max(written, 0)} "
                         f"of {size})")
    return out.tobytes()


# --- PLY -----------------------------------------------------------------------------------------

PLY_DTYPES = {"char": "i1", "uchar": "u1", "int8": "i1", "uint8": "u1", "short": "i2", "ushort": "u2", "int16": "i2",
              "uint16": "u2", "int": "i4", "uint": "u4", "int32": "i4", "uint32": "u4", "float": "f4", "float32": "f4",
              "double": "f8", "float64": "f8"}
PLY_TYPES = {name: np.dtype(code).itemsize for name, code in PLY_DTYPES.items()}
PLY_INTEGERS = {name for name, code in PLY_DTYPES.items() if code[0] in "iu"}


def read_ply(path) -> tuple:
    """Points ``(n, 3)``, normals ``(n, 3)`` or None and colors ``(n, 3)`` in [0, 1] or None (the
    ``red green blue`` properties over 255, as Open3D reads them), from the vertex element of a
    PLY file, parsed here in numpy once :func:`check_ply` has checked the header.

    Ascii: the vertex lines must each hold one number per property (a short, long, blank or
    non-numeric line is refused, where a token reader would shift every later vertex). Binary:
    exactly the bytes the properties declare. A list property of the vertex, or an element with
    list properties before the vertex element in a binary file, is refused: the vertex data's
    place would depend on it."""
    path = Path(path)
    fmt, elements, start = _ply_header(path)
    at = next(i for i, e in enumerate(elements) if e[0] == "vertex")
    _, n, props = elements[at]
    listed = [name for _, is_list, name, _ in props if is_list]
    if listed:
        raise InputError(f"input '{path}': the PLY vertex has a list property ('{listed[0]}'); normalgrasp reads "
                         f"vertices of numbers only")
    names = [name for _, _, name, _ in props]
    if fmt == "ascii":
        with path.open("rb") as f:
            f.seek(start)
            table = _ascii_table(path, f.read(), n, len(props), "PLY", skip=sum(e[1] for e in elements[:at]))
        columns = {name: table[:, i] for i, name in enumerate(names)}
    else:
        if any(is_list for e in elements[:at] for _, is_list, _, _ in e[2]):
            raise InputError(f"input '{path}': a PLY element with list properties comes before the vertex element; "
                             f"normalgrasp reads binary PLY files whose vertices come first")
        offset = start + sum(count * sum(size for size, _, _, _ in p) for _, count, p in elements[:at])
        order = "<" if fmt == "binary_little_endian" else ">"
        record = np.dtype({"names": names, "formats": [order + PLY_DTYPES[kind] for _, _, _, kind in props]})
        with path.open("rb") as f:
            f.seek(offset)
            data = f.read(n * record.itemsize)
        if len(data) < n * record.itemsize:
            raise InputError(f"input '{path}' is truncated: its PLY header says {n} vertices of {record.itemsize} "
                             f"bytes after byte {offset}, {len(data)} bytes follow")
        columns = np.frombuffer(data, record, count=n)
    with np.errstate(all="ignore"):  # any bit pattern is a float: NaN rows are dropped later
        points = np.stack([columns[a] for a in "xyz"], axis=1).astype(float)
        normals = np.stack([columns[a] for a in ("nx", "ny", "nz")], axis=1).astype(float) if "nx" in names else None
        colors = (np.stack([columns[a] for a in ("red", "green", "blue")], axis=1).astype(float) / 255.0
                  if {"red", "green", "blue"} <= set(names) else None)
    return points, normals, colors


def check_ply(path) -> int:
    """Check a PLY header against the file; return its vertex count (:func:`_ply_header`)."""
    _, elements, _ = _ply_header(Path(path))
    return next(count for name, count, _ in elements if name == "vertex")


def _ply_header(path: Path) -> tuple:
    """``(format, elements, data offset)`` of a PLY file whose header is checked against the file;
    ``elements``: ``[name, count, [(size, is_list, property name, type), ...]]``.

    Binary: the elements need at least as many bytes as follow the header (a list entry counts
    its length field only). Ascii: at least one line per element entry."""
    file_size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(MAX_HEADER)
    lines, start = _text_header(path, head, b"end_header", "PLY")
    if lines[0] != ["ply"]:
        raise InputError(f"input '{path}' is not a PLY file: it does not start with 'ply'")
    fmt, elements = None, []
    for words in lines[1:-1]:
        key = words[0]
        if key in ("comment", "obj_info"):
            continue
        if key == "format" and len(words) == 3 and fmt is None:
            fmt = words[1]
        elif key == "element" and len(words) == 3:
            elements.append([words[1], _count(path, words[2], f"element {words[1]}"), []])
        elif key == "property" and elements and len(words) == 3 and words[1] in PLY_TYPES:
            elements[-1][2].append((PLY_TYPES[words[1]], 0, words[2], words[1]))
        elif key == "property" and elements and len(words) == 5 and words[1] == "list" and words[2] in PLY_INTEGERS \
                and words[3] in PLY_TYPES:
            elements[-1][2].append((PLY_TYPES[words[2]], 1, words[4], words[3]))
        else:
            raise InputError(f"input '{path}': bad PLY header line '{' '.join(words)[:60]}'")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"input '{path}': PLY format must be ascii, binary_little_endian or binary_big_endian, got {fmt}")
    vertex = [e for e in elements if e[0] == "vertex"]
    if len(vertex) != 1 or any(len(set(p[2] for p in e[2])) != len(e[2]) for e in elements):
        raise InputError(f"input '{path}': a PLY file needs one 'element vertex', and names each property once")
    props = {name: is_list for _, is_list, name, _ in vertex[0][2]}
    if any(props.get(a, 1) for a in "xyz"):
        raise InputError(f"input '{path}': the PLY vertex lacks x, y or z (got {' '.join(props)[:60]})")
    if 0 < len({"nx", "ny", "nz"} & set(props)) < 3:
        raise InputError(f"input '{path}': the PLY vertex has some of nx, ny, nz but not all three")
    n = vertex[0][1]
    check_size(path, n, n * sum(size for size, _, _, _ in vertex[0][2]))
    if n == 0:
        raise InputError(f"input '{path}': the cloud is empty (element vertex 0)")
    if fmt == "ascii":
        need = sum(count for _, count, _ in elements)
        with path.open("rb") as f:
            f.seek(start)
            have = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))
        if have + (file_size > start and not _ends_with_newline(path)) < need:
            raise InputError(f"input '{path}' is truncated: its PLY header says {need} entries but {have} lines follow it")
    else:
        need = sum(count * sum(size for size, _, _, _ in props_) for _, count, props_ in elements)
        if file_size - start < need:
            raise InputError(f"input '{path}' is truncated: its PLY header needs at least {need} bytes after it, "
                             f"{file_size - start} follow it")
    return fmt, elements, start


def _ends_with_newline(path: Path) -> bool:
    with path.open("rb") as f:
        f.seek(-1, 2)
        return f.read(1) == b"\n"


# --- PNG -----------------------------------------------------------------------------------------

def check_png_depth(path) -> tuple:
    """``(height, width)`` from a PNG's header, refused unless it is a 16-bit grey image within the
    limits whose chunks are all there with their checksums (a truncated PNG decodes to zeros)."""
    path = Path(path)
    check_size(path, 0, path.stat().st_size)
    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR" or len(data) < 33:
        raise InputError(f"input '{path}' is not a PNG file (no PNG signature and IHDR chunk)")
    width, height, bits, colour = struct.unpack(">IIBB", data[16:26])
    if bits != 16 or colour != 0:
        raise InputError(f"input '{path}': a depth PNG must be single-channel 16-bit (millimetres), got "
                         f"{bits}-bit colour type {colour}")
    if width == 0 or height == 0:
        raise InputError(f"input '{path}': its PNG header says {width} x {height} pixels")
    check_size(path, width * height, width * height * 2)
    at, kinds = 8, []
    while at + 12 <= len(data) and kinds[-1:] != [b"IEND"]:
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        end = at + 8 + length
        if end + 4 > len(data) or zlib.crc32(data[at + 4:end]) != struct.unpack(">I", data[end:end + 4])[0]:
            break
        kinds.append(kind)
        at = end + 4
    if kinds[-1:] != [b"IEND"] or b"IDAT" not in kinds:
        raise InputError(f"input '{path}' is a truncated or corrupt PNG (chunk {len(kinds) + 1} is cut short or "
                         f"fails its checksum)")
    return height, width


# --- NPY and NPZ ---------------------------------------------------------------------------------

def npy_header(path, fh, size: int, what: str):
    """``(shape, fortran_order, dtype)`` of the NPY stream ``fh`` of ``size`` bytes, checked: numbers
    only (or an object array, for the caller's safe unpickler), within the limits, and no larger
    than the stream."""
    from numpy.lib import format as npy_format

    try:
        version = npy_format.read_magic(fh)
        read = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}.get(version)
        if read is None:
            raise ValueError(f"NPY version {version} is not supported")
        shape, fortran, dtype = read(fh)
    except Exception as exc:  # any failure to parse an untrusted header (ValueError, SyntaxError, TokenError, ...)
        detail = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise InputError(f"{what} '{path}' is not a readable NumPy file ({detail})") from None
    if dtype.hasobject:
        return shape, fortran, dtype
    if dtype.names is not None or dtype.subdtype is not None or dtype.kind not in "biuf":
        raise InputError(f"{what} '{path}' must hold numbers, got an array of {dtype}")
    count = int(np.prod(shape, dtype=object))
    points = count // shape[-1] if len(shape) == 2 and shape[-1] in (3, 6) else count
    check_size(path, points, count * max(dtype.itemsize, 8))
    if count * dtype.itemsize > size - fh.tell():
        raise InputError(f"{what} '{path}' is truncated: its NPY header says shape {shape} of {dtype} "
                         f"({count * dtype.itemsize} bytes) but {size - fh.tell()} bytes follow it")
    return shape, fortran, dtype


def load_npy(path, fh, size: int, what: str):
    """The array of the NPY stream ``fh``, after :func:`npy_header`; object arrays go to the
    caller as None (they need the safe unpickler)."""
    shape, fortran, dtype = npy_header(path, fh, size, what)
    if dtype.hasobject:
        return None
    count = int(np.prod(shape))
    array = np.frombuffer(fh.read(count * dtype.itemsize), dtype, count=count)
    return array.reshape(shape[::-1]).T if fortran else array.reshape(shape)


def load_npz(path, what: str) -> dict:
    """The arrays of an NPZ file by name, each checked as :func:`load_npy` does."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            members = [m for m in archive.infolist() if m.filename.endswith(".npy")]
            check_size(path, 0, sum(m.file_size for m in members))
            arrays = {}
            for member in members:
                with archive.open(member) as fh:
                    array = load_npy(f"{path}:{member.filename}", fh, member.file_size, what)
                if array is None:
                    raise InputError(f"{what} '{path}': '{member.filename}' is a pickled (object) array; an NPZ must "
                                     f"hold arrays of numbers")
                arrays[member.filename[:-4]] = array
    except (zipfile.BadZipFile, zlib.error, struct.error, OSError, EOFError, ValueError, NotImplementedError,
            RuntimeError) as exc:  # RuntimeError: an encrypted member
        raise InputError(f"{what} '{path}' is not a readable NPZ file ({str(exc).splitlines()[0][:100]})") from None
    return arrays
