"""normalgrasp serve: the real server on a free loopback port gives the library's grasps over HTTP,
refuses every bad request with a 4xx (or closes a slow one) and keeps answering /v1/health."""

import base64
import http.client
import io
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REAL, needs_shared

import normalgrasp
from normalgrasp import Client, detect, load_cloud
from normalgrasp.cli import main
from normalgrasp.errors import ConfigError, InputError
from normalgrasp.frames import transform_points

SRC = Path(normalgrasp.__file__).resolve().parents[1]
READY_SECONDS = 600  # the workers' warm-up on a loaded 2-core machine, with numba's cache warm


def needs_serve():
    pytest.importorskip("fastapi", reason="fastapi is not installed: pip install 'normalgrasp[serve]'")
    pytest.importorskip("uvicorn", reason="uvicorn is not installed: pip install 'normalgrasp[serve]'")


class Server:
    """``python -m normalgrasp serve --port 0 ARGS`` in a subprocess, its port read from its ready line."""

    def __init__(self, *args):
        env = {**os.environ, "PYTHONPATH": str(SRC)}
        self.process = subprocess.Popen([sys.executable, "-m", "normalgrasp", "serve", "--port", "0", *args],
                                        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
        self.lines = []
        ready = threading.Event()

        def read():
            for line in self.process.stderr:
                self.lines.append(line)
                if "ready on http://" in line:
                    ready.set()
            ready.set()

        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(READY_SECONDS) or self.process.poll() is not None:
            self.stop()
            raise RuntimeError(f"the server did not start: {''.join(self.lines)[-2000:]}")
        self.port = int(self.lines[-1].split("ready on http://127.0.0.1:")[1].split()[0])
        self.url = f"http://127.0.0.1:{self.port}"

    def stop(self):
        self.process.terminate()
        try:
            self.process.wait(20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def post(self, body: bytes, content_type="application/json", headers=None):
        """``(status, reply dict)`` of a POST /v1/detect with ``body`` as given."""
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=120)
        conn.request("POST", "/v1/detect", body=body, headers={"Content-Type": content_type, **(headers or {})})
        response = conn.getresponse()
        reply = json.loads(response.read() or b"{}")
        conn.close()
        return response.status, reply

    def healthy(self) -> bool:
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        conn.request("GET", "/v1/health")
        response = conn.getresponse()
        ok = response.status == 200 and json.loads(response.read())["status"] == "ok"
        conn.close()
        return ok


@pytest.fixture(scope="module")
def server():
    needs_serve()
    s = Server("--queue", "1", "--read-timeout", "2", "--header-timeout", "2", "--max-bytes", str(8 * 2**20),
               "--max-points", "1000000")
    yield s
    s.stop()


@pytest.fixture(scope="module")
def tabletop():
    from normalgrasp.scenes import tabletop

    return tabletop(width=320, height=240, fx=262.5)


def request_body(points=None, raw=None, fmt="npy", **fields) -> bytes:
    if raw is None:
        buffer = io.BytesIO()
        np.save(buffer, points)
        raw = buffer.getvalue()
    return json.dumps({"cloud": base64.b64encode(raw).decode(), "format": fmt, **fields}).encode()


def assert_same(a, b, at_least=5):
    assert len(a) == len(b) >= at_least
    np.testing.assert_allclose(a.grasps2world, b.grasps2world, atol=1e-8)
    np.testing.assert_allclose(a.widths, b.widths, atol=1e-8)
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-8)
    np.testing.assert_allclose(a.robust_scores, b.robust_scores, atol=1e-8)
    np.testing.assert_allclose(a.confidences, b.confidences, atol=1e-6)


def test_synthetic_scene_over_http_gives_the_library_grasps(server, tabletop):
    points_camera, camera2world = tabletop
    remote = Client(server.url).detect(points_camera, camera2world=camera2world)
    assert_same(remote, detect(points_camera, camera2world=camera2world))
    assert remote.source == "<array>" and remote.config.gripper.name == "thesis"


def test_a_world_frame_cloud_with_its_viewpoint_gives_the_camera_frame_grasps(server, tabletop):
    points_camera, camera2world = tabletop
    points_world = transform_points(camera2world, points_camera)
    remote = Client(server.url).detect(points_world, viewpoint=camera2world[:3, 3])
    assert_same(remote, detect(points_camera, camera2world=camera2world))


def test_request_options_reach_the_detector(server, tabletop):
    points_camera, camera2world = tabletop
    remote = Client(server.url).detect(points_camera, camera2world=camera2world, gripper="franka", top=3, seed=2,
                                       config={"collision": {"approach_distance": 0.08}})
    config = normalgrasp.load_config(gripper="franka", seed=2, ranking={"top_k": 3}, collision={"approach_distance": 0.08})
    assert_same(remote, detect(points_camera, camera2world=camera2world, config=config), at_least=3)
    assert len(remote) == 3 and remote.config == config


@needs_shared
def test_real_capture_over_http_gives_the_library_grasps(server):
    path = REAL / "gpd" / "table_mug.pcd"
    remote = Client(server.url).detect(path)
    assert_same(remote, detect(load_cloud(path)))
    assert remote.source == "table_mug.pcd"


def test_bad_fields_raise_the_library_errors(server):
    client = Client(server.url)
    with pytest.raises(InputError, match=r"^<array>: 5 valid points, at least 10 are needed$"):
        client.detect(np.random.default_rng(0).random((5, 3)))
    with pytest.raises(ConfigError, match="is not a preset"):
        client.detect(np.zeros((20, 3)), gripper="/etc/passwd")
    with pytest.raises(ConfigError, match=r"config \[ranking\] top_k must be an integer"):
        client.detect(np.zeros((20, 3)), config={"ranking": {"top_k": "x"}})
    with pytest.raises(InputError, match="not both"):
        client.detect(np.zeros((20, 3)), camera2world=np.eye(4), viewpoint=[0, 0, 0])


def test_truncated_cloud_gets_the_cli_message(server):
    pcd = (REAL / "gpd" / "table_mug.pcd").read_bytes() if REAL.is_dir() else None
    if pcd is None:
        buffer = io.BytesIO()
        np.save(buffer, np.zeros((1000, 3)))
        raw, fmt, message = buffer.getvalue()[:5000], "npy", "is truncated: its NPY header says shape (1000, 3)"
    else:
        raw, fmt, message = pcd[:len(pcd) // 2], "pcd", "is truncated: its PCD header says"
    status, reply = server.post(request_body(raw=raw, fmt=fmt, name="half.pcd"))
    assert status == 422 and message in reply["error"] and reply["error"].startswith("input 'half.pcd'"), reply
    assert server.healthy()


@pytest.mark.parametrize("body, content_type, status, message", [
    (b'{"cloud": "AAAA", "form', "application/json", 400, "request body is not JSON"),
    (b"x" * 1000, "text/plain", 415, "content type must be application/json, got 'text/plain'"),
    (b'{"cloud": "AAAA", "format": "obj"}', "application/json", 422, "request field 'format'"),
    (b'{"cloud": "AAAA", "format": "npy", "camera2world": [[1, 2]], "x": 1}', "application/json", 422, "request field"),
])
def test_malformed_requests_get_a_4xx(server, body, content_type, status, message):
    got, reply = server.post(body, content_type)
    assert got == status and message in reply["error"], reply
    assert server.healthy()


def test_a_cloud_over_max_points_gets_422_before_it_is_read(server):
    header = b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2000000\nHEIGHT 1\nPOINTS 2000000\nDATA binary\n"
    status, reply = server.post(request_body(raw=header, fmt="pcd", name="big.pcd"))
    assert status == 422 and reply["error"].startswith("input 'big.pcd' holds 2000000 points, more than the limit of "
                                                       "1000000"), reply
    assert server.healthy()


def test_nan_pose_gets_422(server):
    body = request_body(np.zeros((20, 3)), camera2world=[[float("nan")] * 4] * 4)  # json writes NaN
    assert b"NaN" in body
    status, reply = server.post(body)
    assert status == 422 and reply["error"] == "camera2world contains NaN or inf", reply
    assert server.healthy()


def exchange(port, head: bytes, chunks) -> tuple:
    """``(status, reply)`` of a raw HTTP request: ``head`` then ``chunks`` sent by a thread while
    the reply is read (a server that refuses a body answers before the client has sent it)."""
    with socket.create_connection(("127.0.0.1", port), timeout=60) as s:
        s.sendall(head)

        def send():
            try:
                for chunk in chunks:
                    s.sendall(chunk)
            except OSError:  # the server answered and closed: the rest of the body is not wanted
                pass

        sender = threading.Thread(target=send)
        sender.start()
        data = b""
        try:
            while chunk := s.recv(65536):
                data += chunk
        except OSError:
            pass
        sender.join()
    head, _, body = data.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 "), f"no status line: {data[:200]!r}"
    # a server that closes with the client's body unread makes the kernel reset the connection, and
    # a reset drops what the client had not read: past the server's drain budget the status line
    # may come without its body
    return int(head.split()[1]), json.loads(body) if body else None


def test_50_mb_of_garbage_gets_413_and_is_never_parsed(server):
    garbage = np.random.default_rng(0).integers(0, 256, 50 * 2**20, dtype=np.uint8).tobytes()
    head = (b"POST /v1/detect HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: %d\r\n\r\n" % len(garbage))
    status, reply = exchange(server.port, head, [garbage])
    assert status == 413 and reply["error"] == "request body of 52428800 bytes is over the limit of 8388608 bytes"
    assert server.healthy()


def test_a_body_declared_beyond_the_drain_budget_gets_413(server):
    head = (b"POST /v1/detect HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: %d\r\n\r\n" % 2**30)  # 1 GiB declared, past 8 x 8 MiB: answered unread
    status, _ = exchange(server.port, head, [b"0" * 2**20])  # the message may be lost to the reset
    assert status == 413
    assert server.healthy()


def test_an_oversized_chunked_body_gets_413(server):
    head = b"POST /v1/detect HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
    chunk = b"100000\r\n" + b"0" * 2**20 + b"\r\n"  # 1 MiB chunks, no Content-Length
    status, reply = exchange(server.port, head, [chunk] * 20 + [b"0\r\n\r\n"])
    assert status == 413 and reply["error"] == "request body is over the limit of 8388608 bytes", reply
    assert server.healthy()


def test_a_slow_body_gets_408_and_the_server_answers_meanwhile(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
        s.sendall(b"POST /v1/detect HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{")
        t0 = time.perf_counter()
        assert server.healthy()  # while this client is stalled
        reply = b""
        while chunk := s.recv(4096):  # the server closes after its answer
            reply += chunk
        assert reply.startswith(b"HTTP/1.1 408") and b"not received within 2 s" in reply, reply
        assert 1.5 < time.perf_counter() - t0 < 20
    assert server.healthy()


def test_a_slow_loris_is_disconnected_and_the_server_answers_meanwhile(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
        s.sendall(b"GET /v1/health HTTP/1.1\r\n")
        t0 = time.perf_counter()
        closed = False
        while time.perf_counter() - t0 < 15:
            try:
                s.sendall(b"X")  # one byte of a header at a time, never the end of the headers
            except OSError:
                closed = True
                break
            assert server.healthy()
            s.settimeout(0.5)
            try:
                if s.recv(4096) == b"":
                    closed = True
                    break
            except socket.timeout:
                pass
        assert closed and time.perf_counter() - t0 < 10
    assert server.healthy()


def test_concurrent_requests_are_answered_or_refused_with_503(server, tabletop):
    """Four requests at once on one worker and a queue of one: two are answered with the library's
    grasps, the others get 503; none aborts the process (numba's workqueue layer would)."""
    points_camera, camera2world = tabletop
    body = request_body(points_camera, camera2world=camera2world.tolist())
    barrier, replies = threading.Barrier(4), []

    def one():
        barrier.wait()
        replies.append(server.post(body))

    threads = [threading.Thread(target=one) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    statuses = sorted(status for status, _ in replies)
    assert statuses.count(200) >= 2 and set(statuses) <= {200, 503}, statuses
    expected = detect(points_camera, camera2world=camera2world)
    for status, reply in replies:
        if status == 200:
            np.testing.assert_allclose([g["pose"] for g in reply["grasps"]], expected.grasps2world, atol=1e-8)
        else:
            assert "busy" in reply["error"]
    assert server.healthy()


def test_info_names_the_schema_and_the_limits(server):
    info = Client(server.url).info()
    assert info["schema"] == "normalgrasp.grasps/1" and info["limits"]["max_bytes"] == 8 * 2**20
    assert info["config"]["gripper"]["name"] == "thesis"


@pytest.mark.parametrize("host", ["0.0.0.0", "192.0.2.7", "::"])
def test_non_loopback_bind_without_a_token_is_refused(host, capsys):
    assert main(["serve", "--host", host, "--port", "0"]) == 3
    assert "is not a loopback address: give --token-file" in capsys.readouterr().err


def test_token_and_timeout(tmp_path, tabletop):
    """With --token-file every request but /v1/health needs the token; a detection over --timeout
    gets 504, its worker is replaced, and the next request is answered."""
    needs_serve()
    token = tmp_path / "token"
    token.write_text("0123456789abcdef0123\n")
    s = Server("--token-file", str(token), "--timeout", "0.5")
    try:
        small = request_body(np.zeros((5, 3)))
        assert s.post(small)[0] == 401
        assert s.post(small, headers={"Authorization": "Bearer wrong"})[0] == 401
        assert s.healthy()
        good = {"Authorization": "Bearer 0123456789abcdef0123"}
        assert s.post(small, headers=good)[0] == 422
        points_camera, camera2world = tabletop
        slow = request_body(points_camera, camera2world=camera2world.tolist(), config={"sampling": {"samples": 20000, "rotations": 64}})  # 3 s here
        status, reply = s.post(slow, headers=good)
        assert status == 504 and "longer than the limit of 0.5 s" in reply["error"], reply
        assert s.healthy()
        status, reply = s.post(small, headers=good)  # waits for the replacement worker to warm up
        assert status == 422 and "5 valid points" in reply["error"]
    finally:
        s.stop()


@pytest.mark.parametrize("text, message", [("short", "at least 16 characters"), ("", "at least 16 characters"),
                                           ("0123456789abcdef 0123", "no spaces")])
def test_a_bad_token_file_is_refused(tmp_path, capsys, text, message):
    token = tmp_path / "token"
    token.write_text(text)
    assert main(["serve", "--token-file", str(token), "--port", "0"]) == 3
    assert message in capsys.readouterr().err


def test_a_result_round_trips_through_its_document(tabletop):
    """What the client rebuilds from the service's JSON is the library's result, to the document's 9 decimals."""
    from normalgrasp.pipeline import GraspResult

    points_camera, camera2world = tabletop
    result = detect(points_camera, camera2world=camera2world, config=normalgrasp.load_config(gripper="franka"))
    document = json.loads(json.dumps(result.to_dict()))
    back = GraspResult.from_dict(document)
    assert_same(back, result)
    assert back.config == result.config and back.reason is None and back.source == "<array>"
    assert back.rejected["reasons"] == result.rejected["reasons"][:100]
    np.testing.assert_allclose(back.contact_areas, result.contact_areas, atol=1e-9)
    with pytest.raises(InputError, match="not a normalgrasp.grasps/1 document"):
        GraspResult.from_dict({"schema": "other"})
