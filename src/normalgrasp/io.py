"""Stage 1, load: point clouds and depth images in, grasp files out.

Readers give a :class:`Cloud` in the world frame: the camera frame unless a
``camera2world`` transform (the hand-eye calibration) is given. The camera position is
kept, because normals are oriented towards it.

Files are untrusted: :mod:`normalgrasp.untrusted` checks every header against the file (and
parses PCD and PLY itself) before a reader trusts it, and refuses a file larger than its limits
(``MAX_POINTS``, ``MAX_BYTES``), so a malformed file ends in one InputError line.

Writers are atomic: they write a temporary file beside the target and rename it, so a
failed run never leaves a partly written output; the outputs of one run are renamed together
(:func:`output_set`), so an interrupted run leaves all of the earlier ones.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import pickle
import signal
import stat
import tempfile
import threading
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np

from . import untrusted
from .errors import InputError, check_interrupted
from .frames import as_floats, check_transform, transform_points, rotate_vectors

UNITS = {"m": 1.0, "mm": 0.001}
CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".pts", ".txt", ".npy", ".npz", ".png")
MAX_POSE_BYTES = 2**20  # a camera-pose file larger than this is not a 4x4 matrix
MAX_COORDINATE_M = 1e5  # a point farther than this from the origin is not part of a scene (1e300 overflows)


@dataclass(frozen=True)
class Cloud:
    """A point cloud in the world frame.

    points_world : (n, 3) float, metres
    normals_world : (n, 3) float unit vectors, or None
    colors : (n, 3) float in [0, 1], or None
    camera_position_world : (3,) float, metres -- the viewpoint
    camera2world : (4, 4) float -- the transform the points were mapped with
    source : str -- where the points came from
    """

    points_world: np.ndarray
    normals_world: "np.ndarray | None" = None
    colors: "np.ndarray | None" = None
    camera_position_world: np.ndarray = None
    camera2world: np.ndarray = None
    source: str = "<array>"

    def __len__(self) -> int:
        return len(self.points_world)


def make_cloud(points, normals=None, colors=None, camera2world=None, units: str = "m", source="<array>",
               viewpoint_world=None) -> Cloud:
    """Validate arrays given in the camera frame (or world frame if ``camera2world`` is None)
    and return a :class:`Cloud` in the world frame, metres. Rows with NaN or inf are dropped.

    ``viewpoint_world (3,)`` overrides the camera position (default: the camera2world origin),
    for clouds already in the world frame. ``units`` applies to every length given: the points,
    the translation of ``camera2world`` and ``viewpoint_world``."""
    if units not in UNITS:
        raise InputError(f"units must be one of {sorted(UNITS)}, got {units!r}")
    points = as_floats(points, f"{source}: points")
    if points.ndim != 2 or points.shape[1] not in (3, 6):
        raise InputError(f"{source}: points must have shape (n, 3) or (n, 6), got {points.shape}")
    if points.shape[1] == 6:
        points, normals = points[:, :3], points[:, 3:]
    untrusted.check_size(source, len(points), 0)
    if normals is not None:
        normals = as_floats(normals, f"{source}: normals")
        if normals.shape != points.shape:
            raise InputError(f"{source}: normals shape {normals.shape} does not match points {points.shape}")
    if colors is not None:
        colors = as_floats(colors, f"{source}: colors")
        if colors.shape != points.shape:
            colors = None
    finite = np.all(np.isfinite(points), axis=1)
    if normals is not None:
        finite &= np.all(np.isfinite(normals), axis=1) & (np.linalg.norm(normals, axis=1) > 1e-9)
    if len(points) == 0:
        raise InputError(f"{source}: the cloud is empty")
    if not finite.any():
        raise InputError(f"{source}: every point is NaN or inf")
    points = points[finite] * UNITS[units]
    far = np.abs(points).max(axis=1) > MAX_COORDINATE_M
    if far.any():
        raise InputError(f"{source}: {int(far.sum())} points lie more than {MAX_COORDINATE_M:g} m from the origin "
                         f"(up to {np.abs(points).max():.3g} m): coordinates are metres (or --units mm)")
    if normals is not None:
        normals = normals[finite]
        normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    if colors is not None:
        colors = colors[finite]
    camera2world = np.eye(4) if camera2world is None else check_transform(camera2world, "camera2world").copy()
    camera2world[:3, 3] *= UNITS[units]  # the pose's translation is in the cloud's units
    if viewpoint_world is not None:
        viewpoint_world = as_floats(viewpoint_world, "viewpoint_world")
        if viewpoint_world.shape != (3,) or not np.all(np.isfinite(viewpoint_world)):
            raise InputError(f"the viewpoint must be three finite numbers (x, y, z), got {viewpoint_world.tolist()}")
        viewpoint_world = viewpoint_world * UNITS[units]
    for name, position in (("camera2world translation", camera2world[:3, 3]), ("viewpoint_world", viewpoint_world)):
        if position is not None and not np.abs(position).max() <= MAX_COORDINATE_M:
            raise InputError(f"{source}: the {name} {np.asarray(position).tolist()} lies more than {MAX_COORDINATE_M:g} m "
                             f"from the origin (or is not finite): lengths are metres (or --units mm)")
    if not np.allclose(camera2world, np.eye(4)):
        points = transform_points(camera2world, points)
        if normals is not None:
            normals = rotate_vectors(camera2world, normals)
    return Cloud(
        points_world=np.ascontiguousarray(points),
        normals_world=None if normals is None else np.ascontiguousarray(normals),
        colors=colors,
        camera_position_world=camera2world[:3, 3].copy() if viewpoint_world is None else viewpoint_world,
        camera2world=camera2world,
        source=source,
    )


def points_from_depth(depth_m: np.ndarray, intrinsics) -> np.ndarray:
    """Back-project a depth image ``(h, w)`` in metres (0 or NaN = missing) to camera-frame points.

    intrinsics : (fx, fy, cx, cy) in pixels, or a (3, 3) camera matrix.
    Camera frame: x right, y down, z forward (OpenCV).
    """
    fx, fy, cx, cy = intrinsics_tuple(intrinsics)
    depth_m = as_floats(depth_m, "a depth image")
    if depth_m.ndim != 2:
        raise InputError(f"a depth image must be 2-D (h, w), got shape {depth_m.shape}")
    v, u = np.nonzero(np.isfinite(depth_m) & (depth_m > 0))
    z = depth_m[v, u]
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)


def intrinsics_tuple(intrinsics) -> tuple:
    if intrinsics is None:
        raise InputError("a depth image needs camera intrinsics: pass --intrinsics FX FY CX CY (pixels)")
    K = as_floats(intrinsics, "intrinsics")
    if K.shape == (3, 3):
        K = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    if K.shape != (4,) or not np.all(np.isfinite(K)) or K[0] <= 0 or K[1] <= 0:
        raise InputError(f"intrinsics must be (fx, fy, cx, cy) with fx, fy > 0, or a 3x3 matrix, got {np.asarray(intrinsics).tolist()}")
    return tuple(float(k) for k in K)


def read_depth(path, intrinsics=None):
    """A depth image in metres and its intrinsics from a 16-bit PNG (mm), a float .npy (m), or a
    .npy/.npz dict with ``depth`` and ``intrinsics_matrix`` / ``intrinsics`` / ``K``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"depth frame '{path}' not found")
    if path.suffix.lower() == ".png":
        return _read_png_depth(path), intrinsics_tuple(intrinsics)
    data = _load_numpy(path, "depth frame")
    if isinstance(data, dict):
        if "depth" not in data:
            raise InputError(f"depth frame '{path}' holds keys {sorted(data)}; expected 'depth'")
        return as_floats(data["depth"], f"depth frame '{path}': depth"), intrinsics_tuple(_dict_intrinsics(data, intrinsics))
    data = as_floats(data, f"depth frame '{path}'")
    if data.ndim != 2 or min(data.shape) < 2:
        raise InputError(f"depth frame '{path}': expected a 2-D depth image, got an array of shape {data.shape}")
    return data, intrinsics_tuple(intrinsics)


def load_camera_pose(path) -> np.ndarray:
    """A 4x4 camera2world transform from .npy, .json ({"camera2world": ...}) or whitespace text."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"camera pose file '{path}' not found")
    if path.stat().st_size > MAX_POSE_BYTES:
        raise InputError(f"camera pose file '{path}' is larger than {MAX_POSE_BYTES // 1024} KiB: not a 4x4 matrix")
    if path.suffix == ".npy":
        T = _load_numpy(path, "camera pose file")
        if T is None or isinstance(T, dict):
            raise InputError(f"camera pose file '{path}' holds a pickled object, not a 4x4 matrix of numbers")
        return check_transform(T, f"camera pose in '{path}'")
    try:
        if path.suffix == ".json":
            data = json.loads(path.read_bytes().decode())
            T = data.get("camera2world", data) if isinstance(data, dict) else data
        else:
            T = np.loadtxt(path, ndmin=2)
    except (ValueError, OSError, RecursionError) as exc:  # ValueError: also bad JSON, bad UTF-8
        detail = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise InputError(f"camera pose file '{path}' is not readable as a 4x4 matrix ({detail})") from None
    return check_transform(T, f"camera pose in '{path}'")


def load_cloud(path, units: str = "m", camera2world=None, intrinsics=None, viewpoint_world=None) -> Cloud:
    """Read a cloud file into the world frame (``viewpoint_world``: see :func:`make_cloud`).

    Formats: PLY, PCD (ascii, binary, binary_compressed; organized clouds with NaN), XYZ/TXT/PTS
    (3 or 6 columns), NPY/NPZ (n x 3, n x 6 with normals, a float depth image in metres, or a dict
    with ``depth`` and ``intrinsics_matrix`` as in 6-DOF GraspNet's demo data) and 16-bit PNG
    depth in millimetres. Depth images need ``intrinsics`` unless the file carries them.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"input '{path}' not found")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(f"input '{path}': unknown format '{suffix}' (known: {' '.join(CLOUD_SUFFIXES)})")
    source = str(path)
    normals = colors = None
    if suffix == ".pcd":
        points, normals, colors = untrusted.read_pcd(path)
    elif suffix == ".ply":
        points, normals, colors = untrusted.read_ply(path)
    elif suffix in (".xyz", ".xyzn", ".pts", ".txt"):
        import warnings

        untrusted.check_size(path, 0, path.stat().st_size)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an empty file warns; it is reported below
                data = np.loadtxt(path, ndmin=2, comments="#")
        except ValueError as exc:  # also bytes that are not UTF-8
            raise InputError(f"input '{path}' is not a table of numbers ({str(exc).splitlines()[0][:100]})") from None
        if data.size == 0:
            raise InputError(f"input '{path}': the cloud is empty")
        if data.shape[1] < 3:
            raise InputError(f"input '{path}' needs at least 3 columns (x y z), got {data.shape[1]}")
        points = data[:, :6] if data.shape[1] >= 6 else data[:, :3]
    elif suffix == ".png":
        depth = _read_png_depth(path)
        points = points_from_depth(depth, intrinsics)
    else:
        points, normals = _read_numpy(path, intrinsics)
    return make_cloud(points, normals, colors, camera2world, units if suffix != ".png" else "m", source, viewpoint_world)


def _read_png_depth(path: Path) -> np.ndarray:
    import open3d as o3d

    shape = untrusted.check_png_depth(path)
    image = np.asarray(o3d.io.read_image(str(path)))
    if image.shape != shape or image.dtype != np.uint16:
        raise InputError(f"input '{path}' could not be decoded as the {shape[1]} x {shape[0]} 16-bit image its "
                         f"header announces (truncated or corrupt PNG)")
    return image.astype(float) * 0.001


def _load_numpy(path: Path, what: str):
    """An array, or a dict for .npz files and pickled dicts (as 6-DOF GraspNet's demo frames).

    NumPy's own loader runs arbitrary code from a pickled (object) array when asked to unpickle
    it, so object arrays go through :class:`_ArraysOnly` instead, which builds nothing but
    arrays, dtypes and Python's plain containers."""
    if path.suffix.lower() == ".npz":
        return untrusted.load_npz(path, what)
    size = path.stat().st_size
    with path.open("rb") as fh:
        data = untrusted.load_npy(path, fh, size, what)
        if data is None:  # an object array: its pickle follows the header just read
            data = _unpickle_arrays(path, fh, size, what)
    if data.dtype == object and data.shape == ():
        return data.item()
    return data


MAX_PICKLED_BYTES = 512 * 2**20  # an object .npy larger than this is refused before it is read


def _unpickle_arrays(path: Path, fh, size: int, what: str) -> np.ndarray:
    """The pickled object array that follows the NPY header in ``fh``, built by :class:`_ArraysOnly`."""
    def refused(why):
        return InputError(f"{what} '{path}' is not a readable NumPy file ({why})")

    if size > MAX_PICKLED_BYTES:
        raise refused(f"an object array larger than {MAX_PICKLED_BYTES // 2**20} MiB")
    try:
        data = _ArraysOnly(fh, encoding="latin1").load()
    except Exception as exc:  # any failure on an untrusted pickle: refused, named
        raise refused(f"its pickled content is refused: {str(exc)[:100] or type(exc).__name__}") from None
    if not isinstance(data, np.ndarray):
        raise refused("its pickled content is not an array")
    return data


class _ArraysOnly(pickle.Unpickler):
    """An unpickler that builds arrays, dtypes, NumPy scalars and plain containers only: any other
    class or function a pickle names is refused, so loading runs none of the file's code."""

    NUMPY = {("numpy._core.multiarray", "_reconstruct"), ("numpy._core._multiarray_umath", "_reconstruct"),
             ("numpy._core.multiarray", "scalar"), ("numpy._core._multiarray_umath", "scalar"),
             ("numpy", "ndarray"), ("numpy", "dtype")}

    def find_class(self, module, name):
        import importlib

        if (module, name) == ("_codecs", "encode"):  # bytes pickled under protocol 2
            import codecs

            return codecs.encode
        if module.startswith("numpy.core"):  # written by NumPy 1.x; NumPy 2 renamed the module
            module = "numpy._core" + module[len("numpy.core"):]
        if (module, name) not in self.NUMPY:
            raise pickle.UnpicklingError(f"{module}.{name} is not an array type")
        return getattr(importlib.import_module(module), name)


def _dict_intrinsics(data: dict, intrinsics):
    """Intrinsics given by the user, else those stored with the depth image."""
    if intrinsics is not None:
        return intrinsics
    return data.get("intrinsics_matrix", data.get("intrinsics", data.get("K")))


def _read_numpy(path: Path, intrinsics):
    data = _load_numpy(path, "input")
    if isinstance(data, dict):
        if "depth" in data:
            return points_from_depth(data["depth"], _dict_intrinsics(data, intrinsics)), None
        if "points" in data:
            return as_floats(data["points"], f"input '{path}': points"), data.get("normals")
        raise InputError(f"input '{path}' holds keys {sorted(data)}; expected 'points' or 'depth' (+ intrinsics)")
    data = as_floats(data, f"input '{path}'")
    if data.ndim == 2 and data.shape[1] in (3, 6):
        return data, None
    if data.ndim == 2:
        return points_from_depth(data, intrinsics), None
    raise InputError(f"input '{path}': array of shape {data.shape} is neither points (n x 3 / n x 6) nor a depth image")


def check_output(path, inputs=()) -> Path:
    """``path`` as a Path, or an InputError naming it, before anything is written, when it is one
    of the files ``inputs``, a directory, in a folder that cannot be written, a block device or a
    socket, or a symbolic link owned by another user (see :func:`destination`)."""
    path = Path(path)
    destination(path, inputs)
    return path


def check_outputs(paths, inputs=()) -> None:
    """:func:`check_output` on each of ``paths`` (None entries skipped), and refuse two that name
    one file (a device or a pipe may take several), before anything is written."""
    seen = {}
    for path in paths:
        if path is None:
            continue
        target, direct = destination(path, inputs)
        if not direct and target in seen:
            raise InputError(f"outputs '{seen[target]}' and '{path}' name one file; give each output its own path")
        seen[target] = path


def destination(path, inputs=()) -> "tuple[Path, bool]":
    """Where the bytes for the output ``path`` go, checked, and whether they are written there
    directly (True: a character device such as ``/dev/null``, or a pipe) rather than to a
    temporary file renamed into place (False: a regular file, or a new one).

    A symbolic link is followed: its target is replaced, the link kept. A link owned by another
    user (root excepted) is refused, so that a link planted in a shared folder cannot turn an
    output into an overwrite of the planter's choice."""
    path = Path(path)
    if any(Path(i).is_file() and path.resolve() == Path(i).resolve() for i in inputs if i is not None):
        raise InputError(f"output '{path}' is an input file: it would be overwritten; give another output path")
    if path.is_symlink() and hasattr(os, "geteuid") and path.lstat().st_uid not in (0, os.geteuid()):
        raise InputError(f"output '{path}' is a symbolic link owned by another user: not followed; give another path")
    try:
        mode = path.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):  # new, a link to a file not yet written, or under a file
        mode = None
    except OSError as exc:
        raise InputError(f"cannot write '{path}' ({exc.strerror})") from None
    if mode is not None and (stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)):
        if not os.access(path, os.W_OK):
            raise InputError(f"cannot write '{path}': it is not writable")
        return path.absolute(), True
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(f"output '{path}' is a directory; give a file name")
    if mode is not None and not stat.S_ISREG(mode):
        kind = "a block device" if stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
        raise InputError(f"output '{path}' is {kind}; outputs are files, character devices (/dev/null) or pipes")
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    folder = next(p for p in target.parents if p.exists())  # the one that holds, or will hold, the file
    if not folder.is_dir():
        raise InputError(f"cannot write '{path}': '{folder}' is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"cannot write '{path}': the folder '{folder}' is not writable")
    return target.absolute(), False


def write_atomic(path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path`` and rename it into place.

    Inside :func:`output_set` the rename waits for the end of the set."""
    pending = _PENDING.get()
    if pending is None:
        with output_set():
            write_atomic(path, write)
        return
    pending.add(path, write)


_PENDING = contextvars.ContextVar("normalgrasp_pending_outputs", default=None)


@contextlib.contextmanager
def output_set():
    """The outputs written in this block (by :func:`write_atomic`, :func:`write_json`, the viewers)
    form a set: all of them are written, or none.

    Each is written to a temporary file beside its target; when the block ends they are renamed
    into place one after the other, with SIGINT and SIGTERM held back until the last rename (and
    each target folder locked against other runs' sets). An exception or a signal before then
    removes the temporary files and leaves every earlier output as it was. An output that is a
    character device or a pipe (``/dev/null``, ``/dev/stdout``, a FIFO) is never renamed onto:
    its bytes are kept in memory and written to it when the block ends, before the renames.
    """
    pending = _Pending()
    token = _PENDING.set(pending)
    try:
        yield
        _PENDING.reset(token)
        token = None
        check_interrupted()  # a signal whose exception a library swallowed still stops the set
        pending.commit()
    finally:
        if token is not None:
            _PENDING.reset(token)
        pending.discard()


class _Pending:
    """The temporary files of an :func:`output_set`, with the targets they will replace, and the
    bytes for the devices and pipes it writes directly."""

    def __init__(self):
        self.files = []  # (temporary path, target path)
        self.streams = []  # (path, bytes)
        self.folders = []  # folders made for the outputs, removed again if the set is not written

    def add(self, path, write) -> None:
        target, direct = destination(path)
        if not direct and target in [t for _, t in self.files]:  # a device or a pipe may take several
            raise InputError(f"output '{path}' is named twice; give each output its own path")
        if direct:  # a device or a pipe cannot be renamed onto: its bytes wait for the commit
            buffer = BytesIO()
            write(buffer)
            self.streams.append((target, buffer.getvalue()))
            return
        try:
            missing = [f for f in (target.parent, *target.parent.parents) if not f.exists()]
            target.parent.mkdir(parents=True, exist_ok=True)
            self.folders += missing
            with signals_deferred():  # the temporary file is known before a signal can end the run
                fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
                self.files.append((tmp, target))
        except OSError as exc:
            raise InputError(f"cannot write '{path}' ({exc.strerror})") from None
        with os.fdopen(fd, "wb") as f:
            write(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions

    def commit(self) -> None:
        for path, data in self.streams:  # first, as they may block (a pipe waits for its reader)
            try:
                with open(path, "wb") as f:
                    f.write(data)
            except OSError as exc:
                raise InputError(f"cannot write '{path}' ({exc.strerror})") from None
        self.streams.clear()
        with signals_deferred(), _folders_locked({target.parent for _, target in self.files}):
            while self.files:
                tmp, target = self.files[0]
                try:
                    os.replace(tmp, target)
                except OSError as exc:
                    raise InputError(f"cannot write '{target}' ({exc.strerror})") from None
                self.files.pop(0)
        self.folders.clear()

    def discard(self) -> None:
        with signals_deferred():
            for tmp, _ in self.files:
                try:
                    os.unlink(tmp)
                except FileNotFoundError:
                    pass
            for folder in self.folders:  # deepest first
                try:
                    folder.rmdir()
                except OSError:  # not empty: something else was put there meanwhile
                    pass
            self.files.clear()
            self.streams.clear()
            self.folders.clear()


@contextlib.contextmanager
def signals_deferred():
    """SIGINT and SIGTERM held back in this block and raised again when it ends.

    Python runs signal handlers in the main thread only, so the handlers are swapped for ones
    that note the signal (a thread's signal mask would not do: another thread, numba's or
    Open3D's, takes the signal and Python still raises in the main thread). In another thread
    the block is plain: signals do not interrupt it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught, previous = [], {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda signum, frame: caught.append(signum))
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        if caught:
            signal.raise_signal(caught[0])


@contextlib.contextmanager
def _folders_locked(folders):
    """An exclusive ``flock`` on each folder (in sorted order, so two sets cannot deadlock): two
    runs renaming outputs into the same folder take turns, so neither ends with a mix of both."""
    try:
        import fcntl
    except ImportError:  # not POSIX: each rename is still atomic
        yield
        return
    fds = []
    try:
        for folder in sorted(str(f) for f in folders):
            try:
                fd = os.open(folder, os.O_RDONLY)
            except OSError:  # a folder we may write but not read: no lock, each rename still atomic
                continue
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)  # closing releases the lock


def json_text(result, timing: bool = True) -> str:
    """``result.to_dict()`` as JSON text (schema ``normalgrasp.grasps/1``; with ``timing=False``
    its seconds are null, so the same input and seed give the same text). A NaN or inf is not
    JSON: it is refused as the internal error it would be, in one line, before anything is written."""
    from .errors import NormalGraspError

    try:
        return json.dumps(result.to_dict(timing=timing), indent=1, allow_nan=False) + "\n"
    except ValueError as exc:
        raise NormalGraspError(f"internal error: the result holds a value JSON cannot hold ({exc}); "
                               "nothing was written; please report it with the input") from None


def write_json(result, path) -> None:
    """Write ``result.to_dict()`` as JSON (:func:`json_text`)."""
    text = json_text(result)
    write_atomic(path, lambda f: f.write(text.encode()))


def write_graspnet(result, path) -> None:
    """Write a GraspNet-1Billion ``GraspGroup`` array ``(n, 17)`` as .npy."""
    data = result_bytes(result, "graspnet")
    write_atomic(path, lambda f: f.write(data))


def result_bytes(result, fmt: str = "json", timing: bool = True) -> bytes:
    """The bytes of a result file: ``json`` (:func:`json_text`) or ``graspnet`` (.npy)."""
    if fmt == "graspnet":
        import io

        buffer = io.BytesIO()
        np.save(buffer, result.to_graspnet())
        return buffer.getvalue()
    return json_text(result, timing).encode()
