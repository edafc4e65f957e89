"""A run's outputs are a set: all written or none, also when SIGINT or SIGTERM ends the run at any
moment, and an earlier output at the same path is kept intact until the new set replaces it."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from normalgrasp import scenes

OUTPUTS = ("g.json", "v.html", "v.png")
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A folder with a small cloud and the outputs of an earlier run (``--top 3``) beside it."""
    pytest.importorskip("matplotlib")
    folder = tmp_path_factory.mktemp("outputs")
    points, normals = scenes.box_on_table(spacing=0.003)
    np.save(folder / "box.npy", np.concatenate([points - [0.5, 0.0, 0.6], normals], axis=1))
    proc = subprocess.run(detect_command(folder, "--top", "3"), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return folder, {name: (folder / name).read_bytes() for name in OUTPUTS}


def detect_command(folder, *extra):
    return [sys.executable, "-m", "normalgrasp", "detect", str(folder / "box.npy"), "-o", str(folder / "g.json"),
            "--html", str(folder / "v.html"), "--png", str(folder / "v.png"), "--quiet", *extra]


def restore(folder, earlier):
    for name, data in earlier.items():
        (folder / name).write_bytes(data)


def outcome(folder, earlier) -> str:
    """'earlier' or 'new' when every output is of one run, else a list of what changed; and no
    temporary file is left."""
    assert sorted(p.name for p in folder.iterdir()) == sorted(("box.npy",) + OUTPUTS)
    changed = [name for name in OUTPUTS if (folder / name).read_bytes() != earlier[name]]
    return {0: "earlier", len(OUTPUTS): "new"}.get(len(changed), f"mixed: {changed} changed")


# A driver: the real CLI, with the commit slowed down where the test needs time to send a signal.
DRIVER = textwrap.dedent("""
    import os, sys, time
    import normalgrasp.io as io
    from normalgrasp.cli import main

    window, folder = sys.argv[1], sys.argv[2]
    commit, replace = io._Pending.commit, os.replace

    def slow_commit(self):
        if window == "before rename":  # every temporary file written, none renamed; signals live
            print("ready", flush=True)
            time.sleep(60)
        commit(self)

    def slow_replace(src, dst):
        replace(src, dst)
        if window == "between renames" and str(dst).startswith(folder):  # signals deferred here
            print("ready", flush=True)
            time.sleep(1.0)

    def detect_meeting_a_signal(*args, **kwargs):  # as a library meets one: it drops the exception or converts it
        result = detect(*args, **kwargs)
        try:
            signal.raise_signal(signal.SIGTERM)
            time.sleep(1)
        except BaseException as exc:
            if window == "converted by a library":
                raise ImportError("initialization failed") from exc
        return result

    io._Pending.commit, os.replace = slow_commit, slow_replace
    if window in ("dropped by a library", "converted by a library"):
        import signal
        import normalgrasp.pipeline
        detect, normalgrasp.pipeline.detect = normalgrasp.pipeline.detect, detect_meeting_a_signal
    sys.exit(main(sys.argv[3:]))
""")


@pytest.mark.parametrize("window,expected", [("before rename", "earlier"), ("between renames", "new")])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_outputs_are_written_leaves_one_run_s_set(scene, window, expected, signum):
    folder, earlier = scene
    restore(folder, earlier)
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, window, str(folder), *detect_command(folder)[3:]],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "ready\n"
    if window == "before rename":
        assert any(p.name.startswith(".") for p in folder.iterdir())  # the new set waits in temporary files
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == EXIT[signum], stderr
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert signal.Signals(signum).name in stderr
    assert outcome(folder, earlier) == expected


@pytest.mark.parametrize("delay,signum", [(0.5, signal.SIGTERM), (1.5, signal.SIGINT), (2.5, signal.SIGTERM),
                                          (3.5, signal.SIGINT)])
def test_a_signal_at_any_moment_of_a_real_run(scene, delay, signum):
    folder, earlier = scene
    restore(folder, earlier)
    proc = subprocess.Popen(detect_command(folder), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0:  # the run ended before the signal came
        assert outcome(folder, earlier) == "new"
        return
    assert proc.returncode == EXIT[signum], stderr
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert outcome(folder, earlier) in ("earlier", "new")


@pytest.mark.parametrize("window", ["dropped by a library", "converted by a library"])
def test_a_signal_whose_exception_a_library_drops_or_converts_still_ends_the_run(scene, window):
    folder, earlier = scene
    restore(folder, earlier)
    proc = subprocess.run([sys.executable, "-c", DRIVER, window, str(folder), *detect_command(folder)[3:]],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip() == "normalgrasp: terminated (SIGTERM)"
    assert outcome(folder, earlier) == "earlier"


def test_a_failing_output_leaves_the_outputs_written_before_it(tmp_path):
    from normalgrasp.io import output_set, write_atomic

    kept = tmp_path / "g.json"
    kept.write_bytes(b"earlier\n")

    def fails(f):
        f.write(b"half")
        raise RuntimeError("the renderer failed")

    with pytest.raises(RuntimeError):
        with output_set():
            write_atomic(kept, lambda f: f.write(b"new\n"))
            write_atomic(tmp_path / "v.png", fails)
    assert kept.read_bytes() == b"earlier\n" and sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]
    with pytest.raises(RuntimeError):  # the folders made for a set that is not written are removed
        with output_set():
            write_atomic(tmp_path / "new" / "views" / "v.png", fails)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]
    with output_set():
        write_atomic(kept, lambda f: f.write(b"new\n"))
        assert kept.read_bytes() == b"earlier\n"  # renamed when the set ends
    assert kept.read_bytes() == b"new\n"


def test_an_output_named_twice_in_a_set_is_refused(tmp_path):
    from normalgrasp.errors import InputError
    from normalgrasp.io import output_set, write_atomic

    with pytest.raises(InputError, match="named twice"):
        with output_set():
            write_atomic(tmp_path / "a", lambda f: f.write(b"1"))
            write_atomic(tmp_path / "." / "a", lambda f: f.write(b"2"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "fork"), reason="flock is POSIX")
def test_a_set_waits_while_another_run_renames_into_the_same_folder(tmp_path):
    import fcntl

    from normalgrasp.io import output_set, write_atomic

    target = tmp_path / "g.json"
    target.write_bytes(b"earlier\n")
    fd = os.open(tmp_path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # what another run's commit holds

    def run():
        with output_set():
            write_atomic(target, lambda f: f.write(b"new\n"))

    writer = threading.Thread(target=run)
    writer.start()
    writer.join(1.0)
    assert writer.is_alive() and target.read_bytes() == b"earlier\n"
    os.close(fd)
    writer.join(10)
    assert not writer.is_alive() and target.read_bytes() == b"new\n"


ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def test_a_pipe_is_written_not_replaced(tmp_path):
    import stat

    from normalgrasp.io import write_atomic

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_atomic(fifo, lambda f: f.write(b"grasps\n"))
    reader.join(10)
    assert received == [b"grasps\n"]
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


@pytest.fixture
def null_device(tmp_path):
    """A character device to write to: a private twin of /dev/null when root (so that a
    regression cannot replace the real one), else /dev/null (which a user cannot replace)."""
    if not ROOT:
        return "/dev/null"
    import stat

    path = tmp_path / "null"
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except OSError as exc:  # a folder on a nodev mount, a container without mknod
        pytest.skip(f"cannot make a device node: {exc}")
    return path


def test_a_character_device_is_written_not_replaced(null_device, tmp_path):
    import stat

    from normalgrasp.io import output_set, write_atomic

    before = os.stat(null_device)
    with output_set():
        write_atomic(null_device, lambda f: f.write(b"grasps\n"))
        write_atomic(null_device, lambda f: f.write(b"view\n"))  # a device may take several outputs
        write_atomic(tmp_path / "g.json", lambda f: f.write(b"{}\n"))
    after = os.lstat(null_device)
    assert stat.S_ISCHR(after.st_mode) and (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")] and (tmp_path / "g.json").exists()


def test_cli_writes_to_dev_null(scene, null_device):
    import stat

    folder, _ = scene
    proc = subprocess.run([sys.executable, "-m", "normalgrasp", "detect", str(folder / "box.npy"), "-o", str(null_device),
                           "--html", str(null_device), "--quiet"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert stat.S_ISCHR(os.lstat(null_device).st_mode)


def test_a_symbolic_link_is_followed_and_kept(tmp_path):
    from normalgrasp.io import write_atomic

    (tmp_path / "runs").mkdir()
    target = tmp_path / "runs" / "g.json"
    target.write_bytes(b"earlier\n")
    link = tmp_path / "latest.json"
    link.symlink_to(target)
    write_atomic(link, lambda f: f.write(b"new\n"))
    assert link.is_symlink() and target.read_bytes() == b"new\n"
    dangling = tmp_path / "next.json"
    dangling.symlink_to(tmp_path / "runs" / "next.json")
    write_atomic(dangling, lambda f: f.write(b"new\n"))
    assert dangling.is_symlink() and (tmp_path / "runs" / "next.json").read_bytes() == b"new\n"


def test_sockets_block_devices_and_others_links_are_refused(tmp_path):
    import socket
    import stat

    from normalgrasp.errors import InputError
    from normalgrasp.io import write_atomic

    server = socket.socket(socket.AF_UNIX)
    server.bind(str(tmp_path / "sock"))
    refused = {tmp_path / "sock": "a socket"}
    if ROOT:
        try:
            os.mknod(tmp_path / "disk", stat.S_IFBLK | 0o600, os.makedev(7, 200))
            refused[tmp_path / "disk"] = "a block device"
        except OSError:
            pass
        victim = tmp_path / "victim"
        victim.write_bytes(b"keep\n")
        (tmp_path / "planted").symlink_to(victim)
        os.lchown(tmp_path / "planted", 12345, 12345)
        refused[tmp_path / "planted"] = "owned by another user"
    try:
        for path, words in refused.items():
            with pytest.raises(InputError, match=words):
                write_atomic(path, lambda f: f.write(b"x"))
    finally:
        server.close()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    if ROOT:
        assert (tmp_path / "victim").read_bytes() == b"keep\n"


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX")
def test_a_forked_worker_keeps_the_default_action_of_a_signal():
    # the sim's trials run in forked workers: a SIGTERM ends one as before, without a traceback
    code = textwrap.dedent("""
        import os, signal, time
        from normalgrasp.errors import interrupt_handler
        signal.signal(signal.SIGTERM, interrupt_handler())
        pid = os.fork()
        if pid == 0:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        print(os.WIFSIGNALED(status) and os.WTERMSIG(status))
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt as exc:
            print(type(exc).__name__, exc.signum)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.split() == ["15", "Interrupted", "15"] and proc.stderr == "", proc
