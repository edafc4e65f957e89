"""``normalgrasp batch``: label many inputs with the detector, one result file each, resumable.

    normalgrasp batch frames/ scans/*.pcd more.csv -o labels/ [detect's options]
                      [--engine local|ray] [--address ADDR] [--workers N] [--threads T] [--no-timing]

Inputs are cloud files, folders (every cloud file under them), globs, and manifests: a ``.csv``
with a header and one row per input (:data:`MANIFEST_COLUMNS`; paths relative to the CSV's
folder). Each input's result goes to ``OUT/<name>.json`` (``.npy`` with ``--format
graspnet``), where ``name`` is the input's path relative to the common folder of the inputs
(``6dof_graspnet/mustard.npy``) or a manifest row's ``id``.

The driver is the only writer in ``OUT``. As each input finishes it writes the result file
atomically, then appends a line to ``OUT/journal.jsonl``: the input's SHA-256, the key of its
configuration and the result file's SHA-256. A rerun skips every input whose journal line
matches its current input content, configuration and result file, and runs the others (failed,
missing, changed); killing the driver at any moment loses only the inputs in flight, at most one
per worker. Nothing is fsynced: a killed process loses nothing it has written, and after a
power cut a journal line or result file that did not reach the disk only means that input is
run again (a result is trusted only when its bytes match its journal line). An input that fails gets a journal line and a summary row with
its one-line error; the batch goes on. ``OUT/summary.parquet`` (``summary.jsonl`` without
pyarrow) has one row per input, in input order, rewritten at the end of every run.

Results are the same bytes whatever the engine and the number of workers, apart from the
timing fields of a JSON result (``meta.stages[].seconds`` and ``meta.seconds_total``), which
``--no-timing`` writes as null.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import io
import json
import os
import re
import sys
import time
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path, PurePosixPath

import numpy as np

from . import __version__
from .errors import ConfigError, InputError, NormalGraspError

MANIFEST_COLUMNS = {
    "input": "the cloud file (relative to the CSV's folder, or absolute); required",
    "id": "the result's name in OUT (default: the input's path relative to the inputs' common folder)",
    "camera_pose": "camera2world: a pose file (.npy, .json, text) or 16 numbers, row-major",
    "viewpoint": "x y z: the camera position in the world frame, for clouds given in the world frame",
    "intrinsics": "fx fy cx cy in pixels, for depth images",
    "units": "m or mm",
    "no_table": "true or false: the cloud has no supporting plane (detect's --no-table)",
    "complete": "true or false: the cloud is complete (fused): normals outward (detect's --complete)",
}
FLAGS = {"true": True, "yes": True, "1": True, "false": False, "no": False, "0": False}
MAX_MANIFEST_BYTES = 64 * 2**20  # a manifest larger than this is refused before it is read
SUFFIXES = {"json": ".json", "graspnet": ".npy"}
JOURNAL = "journal.jsonl"
SUMMARY = "summary"
EXIT_FAILED = 100  # exit code 100 + n (n at most 100) when n inputs failed
HASH_CHUNK = 2**20
SUMMARY_COLUMNS = (("name", "string"), ("input", "string"), ("result", "string"), ("grasps", "int64"),
                   ("best_score", "float64"), ("reason", "string"), ("warnings", "string"), ("seconds", "float64"),
                   ("cpu_seconds", "float64"), ("error", "string"), ("input_sha256", "string"), ("key", "string"))


@dataclass(frozen=True)
class Job:
    """One input to label.

    name : the result's path in OUT without its suffix (a relative POSIX path)
    input : the cloud file, an absolute path
    camera2world : (4, 4) as 16 floats row-major, or None (the camera frame is the world frame)
    viewpoint : (3,) camera position in the world frame, in ``units``, or None
    intrinsics : (fx, fy, cx, cy) pixels, or None
    no_table, complete : the row's ``--no-table`` and ``--complete``, or None (as the command line says)
    error : why the manifest row cannot be run (the job is reported, never run), or None
    """

    name: str
    input: str
    camera2world: "tuple | None" = None
    viewpoint: "tuple | None" = None
    intrinsics: "tuple | None" = None
    units: str = "m"
    error: "str | None" = None
    no_table: "bool | None" = None
    complete: "bool | None" = None

    def options(self) -> dict:
        return {"camera2world": self.camera2world, "viewpoint": self.viewpoint, "intrinsics": self.intrinsics,
                "units": self.units, "no_table": self.no_table, "complete": self.complete}

    def config(self, config):
        """``config`` with this job's ``no_table`` and ``complete`` applied."""
        from .normals import NormalParams

        stages = {}
        if self.no_table is not None:
            stages["preprocess"] = {"table": not self.no_table}
        if self.complete is not None:
            stages["normals"] = {"orientation": "outward" if self.complete else NormalParams.orientation}
        return config.replace(**stages) if stages else config


@dataclass(frozen=True)
class Settings:
    """What every input of a batch shares: the detector configuration, the result format, and
    whether JSON results carry their timing."""

    config: DetectorConfig
    format: str = "json"
    timing: bool = True

    def __post_init__(self):
        if self.format not in SUFFIXES:
            raise ConfigError(f"format must be one of {', '.join(SUFFIXES)}, got '{self.format}'")

    def result_path(self, out_dir: Path, name: str) -> Path:
        return out_dir / (name + SUFFIXES[self.format])


# -- inputs ------------------------------------------------------------------------------------

def list_jobs(inputs, camera2world=None, intrinsics=None, units: str = "m", exclude=None, viewpoint=None) -> list:
    """The :class:`Job` of every input: files, folders (every cloud file under them, sorted;
    hidden files and those under the folder ``exclude``, the output, skipped), glob patterns,
    and ``.csv`` manifests. ``camera2world``,
    ``viewpoint``, ``intrinsics`` and ``units`` apply to every input whose manifest row does not
    set its own (a row's camera pose replaces a default viewpoint, and the other way round).
    An input that does not exist is refused (InputError); a manifest row that cannot be read
    becomes a job with an ``error``. Two inputs with the same result name are refused."""
    from .io import CLOUD_SUFFIXES

    pose = None if camera2world is None else _pose_tuple(camera2world)
    defaults = {"camera2world": pose, "viewpoint": None if viewpoint is None else tuple(map(float, viewpoint)),
                "intrinsics": None if intrinsics is None else tuple(map(float, intrinsics)), "units": units}
    rows = []  # (path, id or None, options, error)
    seen = set()
    skip = None if exclude is None else Path(os.path.abspath(exclude))
    for given in inputs:
        given = str(given)
        path = Path(given)
        if path.suffix.lower() == ".csv" and path.is_file():
            rows += _manifest_rows(path, defaults)
            continue
        if path.is_dir():
            found = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in CLOUD_SUFFIXES
                           and not any(part.startswith(".") for part in p.relative_to(path).parts)
                           and not (skip and Path(os.path.abspath(p)).is_relative_to(skip)))
            if not found:
                raise InputError(f"folder '{given}' holds no cloud file ({' '.join(CLOUD_SUFFIXES)})")
        elif path.is_file():
            found = [path]
        elif glob.has_magic(given):
            found = sorted(Path(p) for p in glob.glob(given, recursive=True) if Path(p).is_file())
            if not found:
                raise InputError(f"pattern '{given}' matches no file")
        else:
            raise InputError(f"input '{given}' not found")
        for p in found:
            absolute = os.path.abspath(p)
            if absolute not in seen:  # a file given twice (a folder and a glob) is labelled once
                seen.add(absolute)
                rows.append((absolute, None, defaults, None))
    if not rows:
        raise InputError("no input given")
    unnamed = [os.path.dirname(p) for p, name, _, _ in rows if name is None]
    root = os.path.commonpath(unnamed) if unnamed else ""
    jobs, names = [], {}
    for path, name, options, error in rows:
        name = name if name is not None else PurePosixPath(*Path(os.path.relpath(path, root)).parts).as_posix()
        if name in names:
            raise InputError(f"inputs '{names[name]}' and '{path}' would both be written as '{name}': "
                             "give manifest rows distinct ids")
        names[name] = path
        jobs.append(Job(name, path, options["camera2world"], options["viewpoint"], options["intrinsics"],
                        options["units"], error, options.get("no_table"), options.get("complete")))
    return jobs


def _manifest_rows(path: Path, defaults: dict) -> list:
    """``(input, id, options, error)`` for each row of the manifest ``path``; a bad header or an
    unreadable file is refused (InputError), a bad row is an error of its own."""
    from .io import load_camera_pose

    if path.stat().st_size > MAX_MANIFEST_BYTES:
        raise InputError(f"manifest '{path}' is larger than {MAX_MANIFEST_BYTES // 2**20} MiB")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"manifest '{path}' is not UTF-8 text (byte {exc.start})") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    try:
        table = list(csv.reader(lines))
    except csv.Error as exc:
        raise InputError(f"manifest '{path}' is not a readable CSV ({exc})") from None
    if not table:
        raise InputError(f"manifest '{path}' is empty; its first line names the columns, one of them 'input'")
    header = [h.strip().lower() for h in table[0]]
    unknown = [h for h in header if h not in MANIFEST_COLUMNS]
    if unknown or "input" not in header or len(set(header)) != len(header):
        why = (f"unknown column '{unknown[0]}'" if unknown else "no 'input' column" if "input" not in header
               else "a column named twice")
        raise InputError(f"manifest '{path}': {why} (columns: {', '.join(MANIFEST_COLUMNS)})")
    folder = path.parent
    rows = []
    for number, cells in enumerate(table[1:], start=2):
        row = dict(zip(header, (c.strip() for c in cells)))
        where = f"manifest '{path}' row {number}"
        name = row.get("id") or None
        given = row.get("input", "")
        absolute = os.path.abspath(folder / given) if given else f"{path}#row{number}"
        options, error = dict(defaults), None
        try:
            if len(cells) != len(header):
                raise InputError(f"{len(cells)} cells for {len(header)} columns")
            if not given:
                raise InputError("no input")
            if name is not None:
                _check_name(name)
            if row.get("units"):
                if row["units"] not in ("m", "mm"):
                    raise InputError(f"units must be m or mm, got '{row['units']}'")
                options["units"] = row["units"]
            if row.get("camera_pose") and row.get("viewpoint"):
                raise InputError("give camera_pose (a camera-frame cloud) or viewpoint (a world-frame cloud), not both")
            if row.get("camera_pose"):
                numbers = _numbers(row["camera_pose"])
                pose = load_camera_pose(folder / row["camera_pose"]) if numbers is None else np.reshape(
                    _count(numbers, 16, "camera_pose"), (4, 4))
                options.update(camera2world=_pose_tuple(pose), viewpoint=None)
            if row.get("viewpoint"):
                options.update(viewpoint=_count(_numbers(row["viewpoint"]), 3, "viewpoint"), camera2world=None)
            if row.get("intrinsics"):
                options["intrinsics"] = _count(_numbers(row["intrinsics"]), 4, "intrinsics")
            for flag in ("no_table", "complete"):
                if row.get(flag):
                    if row[flag].lower() not in FLAGS:
                        raise InputError(f"{flag} must be true or false, got '{row[flag]}'")
                    options[flag] = FLAGS[row[flag].lower()]
        except NormalGraspError as exc:
            error = f"{where}: {exc}"
        if name is None and not given:
            name = f"{path.stem}-row{number}"
        rows.append((absolute, name, options, error))
    return rows


def _numbers(text: str) -> "tuple | None":
    try:
        values = tuple(float(v) for v in text.replace(";", " ").split())
    except ValueError:
        return None
    return values if all(np.isfinite(values)) else None


def _count(values, n: int, column: str) -> tuple:
    if values is None or len(values) != n:
        raise InputError(f"{column} must be {n} numbers separated by spaces")
    return values


def _pose_tuple(camera2world) -> tuple:
    from .frames import check_transform

    return tuple(float(v) for v in np.ravel(check_transform(camera2world, "camera2world")))


def _check_name(name: str) -> None:
    parts = PurePosixPath(name).parts
    if name.startswith("/") or "\\" in name or not parts or any(p in (".", "..") or len(p) > 200 for p in parts):
        raise InputError(f"id '{name}' must be a relative path inside the output folder (no '..', no leading '/')")


# -- one input ---------------------------------------------------------------------------------

def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(HASH_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def job_key(job: Job, settings: Settings) -> str:
    """SHA-256 of everything besides the input's bytes that the result depends on: the job's
    reading options, the detector configuration, the format, the timing flag, the version and the
    detector's code (:func:`~normalgrasp.pipeline.detector_fingerprint`: a changed detector redoes
    every input, released or not)."""
    from .pipeline import detector_fingerprint

    text = json.dumps({"options": job.options(), "config": settings.config.to_dict(), "format": settings.format,
                       "timing": settings.timing, "version": __version__, "detector": detector_fingerprint()},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class Labeller:
    """Runs in a worker: labels one :class:`Job` per call and returns its record, with the
    result file's bytes under ``data`` (None when the input failed)."""

    def __init__(self, settings: Settings):
        self.settings = settings

    def __call__(self, job: Job) -> dict:
        from .io import result_bytes
        from .pipeline import detect_file

        t0, cpu0 = time.perf_counter(), time.process_time()
        record = {"input_sha256": None, "grasps": None, "best_score": None, "reason": None, "warnings": None,
                  "error": None, "data": None}
        try:
            if not os.path.isfile(job.input):
                raise InputError(f"input '{job.input}' not found")
            record["input_sha256"] = file_sha256(job.input)
            camera2world = None if job.camera2world is None else np.reshape(job.camera2world, (4, 4))
            _, result = detect_file(job.input, job.config(self.settings.config), units=job.units,
                                    camera2world=camera2world, intrinsics=job.intrinsics, viewpoint_world=job.viewpoint)
            record.update(data=result_bytes(result, self.settings.format, self.settings.timing), grasps=len(result),
                          best_score=float(result.scores[0]) if len(result) else None, reason=result.reason,
                          warnings="; ".join(result.warnings) or None)
        except (NormalGraspError, OSError, MemoryError) as exc:
            record["error"] = str(exc) if isinstance(exc, NormalGraspError) else f"{type(exc).__name__}: {exc}"
        record["seconds"] = round(time.perf_counter() - t0, 6)
        record["cpu_seconds"] = round(time.process_time() - cpu0, 6)  # the worker's CPU time: what a core costs
        return record


# -- the batch ---------------------------------------------------------------------------------

def run_batch(jobs, out_dir, settings: Settings, *, engine: str = "local", workers: "int | None" = None,
              threads: "int | None" = 1, address: "str | None" = None, timeout: float = 600.0, redo: bool = False,
              progress=None) -> dict:
    """Label every job into ``out_dir``; returns the counts ``{"inputs", "done", "skipped",
    "failed", "seconds", "summary"}``.

    Jobs whose journal line in ``out_dir`` matches their input, key and result file are skipped
    (all are run with ``redo``). ``engine``, ``workers``, ``threads``, ``address`` and
    ``timeout`` (seconds per input) are those of :func:`normalgrasp.engines.serve`.
    ``progress`` is called ``(done, total, failed)`` after each input run."""
    from .engines import serve

    out = _output_folder(out_dir, jobs)
    t0 = time.perf_counter()
    with _Lock(out):
        remove_temporaries(out)
        journal = {} if redo else read_journal(out / JOURNAL)
        rows, todo = {}, []
        for job in jobs:
            key = job_key(job, settings)
            if job.error is not None:
                rows[job.name] = _row(job, key, error=job.error)
            elif _still_valid(journal.get(job.name), job, key, settings.result_path(out, job.name)):
                rows[job.name] = journal[job.name]
            else:
                todo.append((job, key))
        skipped, failed = len(rows) - sum(1 for r in rows.values() if r["error"]), 0
        try:
            done = serve(partial(Labeller, settings), [job for job, _ in todo], workers, engine=engine,
                         address=address, threads=threads, timeout=timeout)
            if progress is not None and todo:
                progress(0, len(todo), 0)
            with open(out / JOURNAL, "ab") as log, closing(done):  # closing: the workers stop on Ctrl-C too
                for n, item in enumerate(done, start=1):
                    job, key = todo[item.index]
                    record = item.value if item.error is None else {"error": item.error}
                    row = _finish(out, job, key, record, settings)
                    log.write((json.dumps(row) + "\n").encode())
                    log.flush()  # in the OS's hands: a killed driver loses nothing written (see the module docstring)
                    rows[job.name] = row
                    failed += row["error"] is not None
                    if progress is not None:
                        progress(n, len(todo), failed)
        finally:
            summary = write_summary([rows[j.name] for j in jobs if j.name in rows], out)
    failed = sum(1 for r in rows.values() if r["error"])
    return {"inputs": len(jobs), "done": len(todo), "skipped": skipped, "failed": failed,
            "seconds": time.perf_counter() - t0, "summary": summary}


def _output_folder(out_dir, jobs) -> Path:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"output folder '{out}' is a file; give a folder")
    absolute = Path(os.path.abspath(out))
    for job in jobs:
        if Path(job.input).is_relative_to(absolute):
            raise InputError(f"input '{job.input}' is inside the output folder '{out}'; give another output folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder '{out}' ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"cannot write in the output folder '{out}'")
    return out


class _Lock:
    """An exclusive lock on ``OUT/.lock`` while a batch writes there: a second batch on the same
    folder is refused instead of interleaving its journal lines."""

    def __init__(self, out: Path):
        self.path = out / ".lock"

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            self.file = None
            return self
        self.file = open(self.path, "a")
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.file.close()
            raise InputError(f"another batch is writing to '{self.path.parent}'; wait for it or give another "
                             "output folder") from None
        return self

    def __exit__(self, *exc):
        if self.file is not None:
            self.file.close()


TEMPORARY = re.compile(r"^\..+\.(json|npy|parquet|jsonl)\.[a-z0-9_]{8}$")  # write_atomic's, of a killed run


def remove_temporaries(out: Path) -> None:
    """Remove the temporary files that a run killed while writing a file left in ``out``."""
    for folder, _, files in os.walk(out):
        for name in files:
            if TEMPORARY.match(name):
                os.unlink(os.path.join(folder, name))


def read_journal(path: Path) -> dict:
    """The last journal line of each input name. Lines that are not complete JSON objects (the
    one a kill cut short) are ignored, and a cut-short last line is removed so the next line
    starts on a line of its own."""
    if not path.is_file():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]
        with open(path, "r+b") as f:
            f.truncate(len(data))
    rows = {}
    for line in data.splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and isinstance(row.get("name"), str):
            rows[row["name"]] = row
    return rows


def _still_valid(row, job: Job, key: str, result: Path) -> bool:
    """Whether ``row`` (the input's last journal line) still stands for ``job``: same key, no
    error, the result file unchanged since, and the input's bytes unchanged."""
    if not row or row.get("error") is not None or row.get("key") != key or not result.is_file():
        return False
    try:
        return file_sha256(result) == row.get("result_sha256") and file_sha256(job.input) == row.get("input_sha256")
    except OSError:
        return False


def _row(job: Job, key: str, **fields) -> dict:
    row = {"name": job.name, "input": job.input, "result": None, "grasps": None, "best_score": None, "reason": None,
           "warnings": None, "seconds": None, "cpu_seconds": None, "error": None, "input_sha256": None, "key": key, "result_sha256": None}
    row.update(fields)
    return row


def _finish(out: Path, job: Job, key: str, record: dict, settings: Settings) -> dict:
    """Write a finished input's result file (or remove a stale one when it failed) and return
    its journal row."""
    from .io import write_atomic

    path = settings.result_path(out, job.name)
    fields = {k: record.get(k) for k in ("grasps", "best_score", "reason", "warnings", "seconds", "cpu_seconds",
                                         "error", "input_sha256")}
    if record.get("error") is None:
        data = record["data"]
        write_atomic(path, lambda f: f.write(data))
        fields.update(result=path.relative_to(out).as_posix(), result_sha256=hashlib.sha256(data).hexdigest())
    elif path.is_file():
        path.unlink()  # a result of another configuration or of other input bytes would be taken for this one's
    return _row(job, key, **fields)


def write_summary(rows: list, out: Path) -> Path:
    """``out/summary.parquet`` (``summary.jsonl`` without pyarrow): one row per input with
    :data:`SUMMARY_COLUMNS`, written atomically."""
    from .io import write_atomic

    table = [{name: r.get(name) for name, _ in SUMMARY_COLUMNS} for r in rows]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        path = out / f"{SUMMARY}.jsonl"
        text = "".join(json.dumps(r) + "\n" for r in table)
        write_atomic(path, lambda f: f.write(text.encode()))
        return path
    schema = pa.schema([(name, getattr(pa, kind)()) for name, kind in SUMMARY_COLUMNS])
    buffer = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(table, schema=schema), buffer)
    path = out / f"{SUMMARY}.parquet"
    write_atomic(path, lambda f: f.write(buffer.getvalue()))
    return path


def read_summary(out_dir) -> list:
    """The rows of a batch's summary (parquet or JSONL) as dicts."""
    out = Path(out_dir)
    if (out / f"{SUMMARY}.parquet").is_file():
        import pyarrow.parquet as pq

        return pq.read_table(out / f"{SUMMARY}.parquet").to_pylist()
    return [json.loads(line) for line in (out / f"{SUMMARY}.jsonl").read_text().splitlines() if line]


# -- the command line --------------------------------------------------------------------------

class Bar:
    """One updating line on stderr: inputs done, a bar, rate and ETA; only on a terminal."""

    def __init__(self, enabled: bool, width: int = 24):
        self.enabled = enabled and sys.stderr.isatty()
        self.width = width
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, failed: int) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K" + progress_line(done, total, failed, time.perf_counter() - self.t0, self.width))
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def progress_line(done: int, total: int, failed: int, elapsed: float, width: int = 24) -> str:
    """``' 45/180 [######------------------]  25%  1.00/s  ETA 2:15  2 failed'``."""
    filled = int(width * done / total) if total else width
    rate = done / elapsed if elapsed > 0 else 0.0
    eta = _clock((total - done) / rate) if rate > 0 else "?"
    line = f"{done:>{len(str(total))}}/{total} [{'#' * filled}{'-' * (width - filled)}] {100 * done / max(total, 1):3.0f}%  " \
           f"{rate:.2f}/s  ETA {eta}"
    return line + (f"  {failed} failed" if failed else "")


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def add_arguments(parser) -> None:
    from .cli import add_detector_arguments
    from .engines import ENGINES

    parser.add_argument("inputs", nargs="+", help="cloud files, folders, glob patterns, or .csv manifests "
                        f"(columns: {', '.join(MANIFEST_COLUMNS)}; only 'input' is required)")
    parser.add_argument("-o", "--output", required=True, help="output folder: a result file per input, "
                        f"{JOURNAL} and {SUMMARY}.parquet ({SUMMARY}.jsonl without pyarrow)")
    parser.add_argument("--format", choices=tuple(SUFFIXES), default="json",
                        help="json (normalgrasp schema, as detect writes it) or graspnet (GraspNet-1Billion GraspGroup .npy)")
    add_detector_arguments(parser)
    parser.add_argument("--engine", choices=ENGINES, default="local",
                        help="local: worker processes on this machine (default); ray: Ray actors, "
                             "pip install 'normalgrasp[ray]'")
    parser.add_argument("--address", default=None, help="Ray cluster address (ray engine; default: start a local one)")
    parser.add_argument("--workers", type=int, default=None, help="parallel workers (default: one per CPU)")
    parser.add_argument("--threads", type=int, default=1, help="threads per worker (default 1)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds one input may take (default 600)")
    parser.add_argument("--no-timing", action="store_true",
                        help="write the JSON results' seconds as null, so results are byte-identical across runs")
    parser.add_argument("--redo", action="store_true", help="label every input again, even those already done")


def run(args) -> int:
    from .cli import check_pose_or_viewpoint, detector_config
    from .io import load_camera_pose

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    if args.threads < 1:
        raise ConfigError(f"--threads must be >= 1, got {args.threads}")
    if not args.timeout > 0:
        raise ConfigError(f"--timeout must be > 0 s, got {args.timeout}")
    if args.address is not None and args.engine != "ray":
        raise ConfigError("--address is for the ray engine: add --engine ray")
    check_pose_or_viewpoint(args)
    settings = Settings(detector_config(args), args.format, timing=not args.no_timing)
    camera2world = load_camera_pose(args.camera_pose) if args.camera_pose else None
    jobs = list_jobs(args.inputs, camera2world, args.intrinsics, args.units, exclude=args.output,
                     viewpoint=args.viewpoint)
    bar = Bar(not args.quiet)
    try:
        counts = run_batch(jobs, args.output, settings, engine=args.engine, workers=args.workers, threads=args.threads,
                           address=args.address, timeout=args.timeout, redo=args.redo, progress=bar)
    finally:
        bar.close()
    if not args.quiet:
        rate = counts["done"] / counts["seconds"] if counts["seconds"] > 0 else 0.0
        print(f"{counts['inputs']} inputs: {counts['done']} run in {counts['seconds']:.1f} s ({rate:.2f}/s), "
              f"{counts['skipped']} done before, {counts['failed']} failed -> {counts['summary']}")
    if counts["failed"]:
        print(f"normalgrasp: {counts['failed']} of {counts['inputs']} inputs failed (their errors: {counts['summary']})",
              file=sys.stderr)
        return EXIT_FAILED + min(counts["failed"], 100)
    return 0
