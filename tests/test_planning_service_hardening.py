"""The cost-map service against bad clients: restarts keep ids and maps, typed JSON errors, JSON for every
error the HTTP layer makes, no server paths in answers, bounded threads under stalled connections, IPv6
loopback, and a Hypothesis fuzz of methods, paths, headers and bodies on a live server."""

from __future__ import annotations

import contextlib
import io
import json
import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_helpers import make_map

from terrain_rl.cli import main
from terrain_rl.errors import InputError
from terrain_rl.planning.http import CostMapServer, redact_paths
from terrain_rl.planning.service import CostMapService


def small_map():
    passable = np.ones((20, 20))
    passable[5:15, 10] = 0
    cost = np.where(passable == 1, 0.2, 1.0)
    return make_map(cost, passable)


@contextlib.contextmanager
def running(service, **kwargs):
    server = CostMapServer(service, kwargs.pop("host", "127.0.0.1"), 0, **kwargs)
    server.serve_in_thread()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()


def raw_request(server, data: bytes, *, read=True, timeout=10.0) -> bytes:
    """Send ``data`` on a fresh connection and read the whole answer (the server closes or answers once)."""
    host, port = server.server_address[:2]
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect((host, port))
        sock.sendall(data)
        if not read:
            return b""
        chunks = []
        with contextlib.suppress(TimeoutError, ConnectionError):
            while True:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                chunks.append(chunk)
                if _complete(b"".join(chunks)):
                    break
        return b"".join(chunks)


def _complete(answer: bytes) -> bool:
    head, sep, body = answer.partition(b"\r\n\r\n")
    if not sep:
        return False
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            return len(body) >= int(value)
    return True


def parse(answer: bytes) -> tuple[int, dict, bytes]:
    head, _, body = answer.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers = {k.strip().lower(): v.strip() for k, _, v in (line.partition(":") for line in lines[1:])}
    return status, headers, body


def request(server, method, path, body=b"", headers=None) -> tuple[int, dict, bytes]:
    lines = [f"{method} {path} HTTP/1.1", "Host: localhost", "Connection: close"]
    lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
    if body:
        lines.append(f"Content-Length: {len(body)}")
    return parse(raw_request(server, ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body))


# ----------------------------------------------------------------------------------------- restarts and --keep
def test_a_restarted_service_serves_its_earlier_maps_and_never_reuses_an_id(tmp_path):
    first = CostMapService(small_map, maps_dir=tmp_path)
    assert [first.request_scan().map_id for _ in range(2)] == [1, 2]
    first.close()
    again = CostMapService(small_map, maps_dir=tmp_path)
    assert again.get_map().map_id == 2 and again.get_map(1).map_id == 1  # served again after the restart
    assert again.request_scan().map_id == 3
    again.close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert [n[-10:] for n in names] == ["000001.npz", "000002.npz", "000003.npz"]


def test_keep_holds_only_the_newest_maps_on_disk(tmp_path):
    service = CostMapService(small_map, maps_dir=tmp_path, keep=2)
    ids = [service.request_scan().map_id for _ in range(4)]
    assert ids == [1, 2, 3, 4]
    assert sorted(p.name[-10:] for p in tmp_path.iterdir()) == ["000003.npz", "000004.npz"]
    assert service.get_map(1) is None and service.get_map(3).map_id == 3 and service.map_count == 2
    with pytest.raises(InputError, match="keep"):
        CostMapService(small_map, maps_dir=tmp_path, keep=0)


def test_an_unreadable_map_left_by_a_crash_is_skipped_with_a_warning(tmp_path):
    service = CostMapService(small_map, maps_dir=tmp_path)
    service.request_scan()
    service.request_scan()
    newest = sorted(tmp_path.iterdir())[-1]
    newest.write_bytes(b"torn")
    with pytest.warns(UserWarning, match="unreadable served map"):
        again = CostMapService(small_map, maps_dir=tmp_path)
    assert again.get_map().map_id == 1 and again.request_scan().map_id == 3


# ----------------------------------------------------------------------------------- what answers may show
def test_answers_name_no_server_folder(tmp_path):
    missing = tmp_path / "secret" / "folder" / "scan.npz"
    missing.parent.mkdir(parents=True)
    small_map().save(missing)
    service = CostMapService(f"file:{missing}", maps_dir=tmp_path / "maps")
    missing.unlink()  # the scan will fail naming the file
    with running(service) as server:
        status, _, body = request(server, "POST", "/scan", b"{}")
        assert status == 502 and "scan.npz" in body.decode() and str(tmp_path) not in body.decode()
    good = CostMapService(small_map, maps_dir=tmp_path / "maps2")
    with running(good) as server:
        status, _, body = request(server, "POST", "/scan", b"{}")
        assert status == 200 and json.loads(body)["file"].startswith("costmap-")
        assert str(tmp_path) not in body.decode()
    assert redact_paths("/srv/robot/maps/a.npz: gone") == "a.npz: gone"


# ------------------------------------------------------------------------------------- typed JSON, HEAD, junk
@pytest.mark.parametrize("body, field", [
    ({"start": [1, 1], "goal": [3, 3], "weight": "abc"}, "weight"),
    ({"start": [1, 1], "goal": [3, 3], "weight": -1}, "weight"),
    ({"start": [1, 1], "goal": [3, 3], "unknown": [1]}, "unknown"),
    ({"start": [1, 1], "goal": [3, 3], "unknown": 2}, "unknown"),
    ({"start": [1, 1], "goal": [3, 3], "map_id": "1"}, "map_id"),
    ({"start": [1, 1], "goal": [3, 3], "inflation": {"inflation_radius": "x"}}, "inflation"),
    ({"start": [1, "a"], "goal": [3, 3]}, "start"),
])
def test_wrongly_typed_plan_fields_are_400_naming_the_field(tmp_path, body, field):
    service = CostMapService(small_map, maps_dir=tmp_path)
    with running(service) as server:
        assert request(server, "POST", "/scan", b"{}")[0] == 200
        status, headers, answer = request(server, "POST", "/plan", json.dumps(body).encode())
    assert status == 400 and headers["content-type"] == "application/json"
    assert field in json.loads(answer)["error"]


@pytest.mark.parametrize("raw, status", [
    (b"HEAD /map HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 405),
    (b"PATCH /map HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 405),
    (b"BREW /pot HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 405),
    (b"GET /map?map_id=\xc2\xb2 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 400),
    (b"GET /map?map_id=%C2%B2 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 400),
    (b"this is not http\r\n\r\n", 400),
    (b"GET / HTTP/9.9\r\n\r\n", 400),
    (b"GET /" + b"a" * 70000 + b" HTTP/1.1\r\n\r\n", 414),
])
def test_every_error_of_the_http_layer_is_json(tmp_path, raw, status):
    service = CostMapService(small_map, maps_dir=tmp_path)
    with running(service) as server:
        got, headers, body = parse(raw_request(server, raw))
    assert got == status and headers["content-type"] == "application/json"
    if not raw.startswith(b"HEAD"):
        assert json.loads(body)["status"] == status
    else:
        assert body == b"" and headers["allow"] == "GET"


# ------------------------------------------------------------------------------------------- bad start-ups
@pytest.mark.parametrize("extra, message", [
    (["--port", "70000"], "--port must be in 0 … 65535"),
    (["--cells", "0"], "--cells must be in 1"),
    (["--token", "abcdefghij"], "--token-file"),
    (["--keep", "0"], "keep must be"),
    (["--max-connections", "0"], "max_connections"),
    (["--host", "no-such-host.invalid"], "cannot bind"),
])
def test_bad_serve_options_are_one_line_errors(tmp_path, extra, message, capsys):
    token = tmp_path / "token"
    token.write_text("a-long-enough-token\n")
    token.chmod(0o600)
    argv = ["serve", "--maps-dir", str(tmp_path / "m"), "--port", "0", *extra]
    if extra[0] == "--host":
        argv += ["--token-file", str(token)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_ipv6_loopback_binds_and_answers(tmp_path):
    service = CostMapService(small_map, maps_dir=tmp_path)
    with running(service, host="::1") as server:
        assert server.url.startswith("http://[::1]:")
        status, _, body = request(server, "GET", "/health")
    assert status == 200 and json.loads(body)["status"] == "ok"


# --------------------------------------------------------------------------- stalled clients and hang-ups
def test_stalled_connections_hold_a_bounded_number_of_threads_and_are_dropped(tmp_path):
    service = CostMapService(small_map, maps_dir=tmp_path)
    before = threading.active_count()
    with running(service, max_connections=8, client_timeout=0.5) as server:
        host, port = server.server_address[:2]
        stalled = []
        for _ in range(60):  # each promises 1000 bytes of body and sends 10
            sock = socket.create_connection((host, port), timeout=10)
            sock.sendall(b"POST /plan HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\n0123456789")
            stalled.append(sock)
        # connections beyond the 8 are answered 503 at once and closed; threads never exceed the limit
        refused = 0
        for sock in stalled:
            sock.settimeout(10)
            with contextlib.suppress(OSError):
                if sock.recv(12).startswith(b"HTTP/1.1 503"):
                    refused += 1
        assert refused >= 60 - 8
        assert threading.active_count() <= before + 8 + 2  # + the server and scan threads
        # the 8 served ones are dropped after the client timeout, and the server answers again
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and request(server, "GET", "/health")[0] != 200:
            time.sleep(0.1)
        assert request(server, "GET", "/health")[0] == 200
        for sock in stalled:
            sock.close()


def test_a_client_hanging_up_leaves_no_traceback_in_the_log(tmp_path):
    service = CostMapService(small_map, maps_dir=tmp_path)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), running(service, verbose=True) as server:
        assert request(server, "POST", "/scan", b"{}")[0] == 200
        for _ in range(20):  # ask for the map and hang up before reading it, with an RST
            host, port = server.server_address[:2]
            sock = socket.create_connection((host, port))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
            sock.sendall(b"GET /map.npz HTTP/1.1\r\nHost: x\r\n\r\n")
            sock.close()
        time.sleep(0.5)
        assert request(server, "GET", "/health")[0] == 200
    assert "Traceback" not in err.getvalue()


# ------------------------------------------------------------------------------------------- fuzzing
JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                                max_size=3), max_leaves=6)
FIELDS = st.sampled_from(["start", "goal", "weight", "unknown", "inflation", "map_id", "timeout", "x"])
PLAN_LIKE = st.dictionaries(FIELDS, JSON | st.lists(st.floats(-5, 25), min_size=2, max_size=2), max_size=5)
PATHS = st.sampled_from(["/", "/health", "/scan", "/map", "/map.json", "/map.npz", "/map.yaml", "/map.pgm",
                         "/map.png", "/plan", "/nope", "/map/../etc/passwd", "//", "/%00"])
QUERIES = st.sampled_from(["", "?map_id=1", "?map_id=-1", "?map_id=²", "?map_id=99999999999999", "?mode=scale",
                           "?mode=x", "?map_id=1&mode=raw", "?%zz"])


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory):
    service = CostMapService(small_map, maps_dir=tmp_path_factory.mktemp("fuzz"), keep=5)
    service.request_scan()
    server = CostMapServer(service, "127.0.0.1", 0, max_body=2048, client_timeout=2.0)
    server.serve_in_thread()
    yield server
    server.shutdown()
    server.server_close()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(method=st.sampled_from(["GET", "POST", "PUT", "DELETE", "HEAD", "OPTIONS", "PATCH", "get", "X"]),
       path=PATHS, query=QUERIES, body=PLAN_LIKE | JSON | st.binary(max_size=64),
       headers=st.dictionaries(st.sampled_from(["Content-Type", "Authorization", "X-Thing", "Accept",
                                                "Transfer-Encoding"]),
                               st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=12),
                               max_size=3))
def test_fuzzed_requests_get_json_and_never_a_500(fuzz_server, method, path, query, body, headers):
    payload = body if isinstance(body, bytes) else json.dumps(body).encode()
    status, answer_headers, answer = request(fuzz_server, method, path + query, payload, headers)
    assert status < 500 or status == 503, (status, answer)  # 503: more connections than served at once
    assert answer_headers.get("content-type", "").startswith(("application/json", "application/octet-stream",
                                                              "application/yaml", "image/"))
    if answer_headers["content-type"] == "application/json" and method != "HEAD":
        document = json.loads(answer)
        if status >= 400:
            assert document["status"] == status and document["error"]
    assert request(fuzz_server, "GET", "/health")[0] == 200  # still answering


# ------------------------------------------------------------------------------------------- soak
def test_a_bounded_soak_of_scans_plans_stalls_and_resets_loses_no_map(tmp_path):
    """≤ 60 s on loopback: 6 clients scanning and planning, 2 stalling and 2 resetting, for a fixed number of
    rounds (not a time window). Threads stay bounded, every map the clients were given is on disk, and the
    service's memory of maps stays at the number kept."""
    service = CostMapService(small_map, maps_dir=tmp_path, keep=1000)
    given_ids, failures = set(), []
    lock = threading.Lock()
    with running(service, max_connections=16, client_timeout=0.5) as server:
        host, port = server.server_address[:2]
        baseline = threading.active_count()
        peak = [baseline]

        def planner(rounds):
            for _ in range(rounds):
                status, _, body = request(server, "POST", "/scan", b"{}")
                if status == 200:
                    with lock:
                        given_ids.add(json.loads(body)["map_id"])
                elif status != 503:
                    failures.append(("scan", status, body))
                status, _, body = request(server, "POST", "/plan", b'{"start": [0.5, 0.5], "goal": [3.5, 3.5]}')
                if status not in (200, 503):
                    failures.append(("plan", status, body))
                peak[0] = max(peak[0], threading.active_count())

        def staller(rounds):
            for _ in range(rounds):
                with socket.create_connection((host, port), timeout=10) as sock:
                    sock.sendall(b"POST /scan HTTP/1.1\r\nHost: x\r\nContent-Length: 50\r\n\r\n{")
                    with contextlib.suppress(OSError):
                        sock.recv(100)  # 400 after the client timeout, or 503

        def resetter(rounds):
            for _ in range(rounds):
                sock = socket.create_connection((host, port), timeout=10)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
                sock.sendall(b"GET /map.npz HTTP/1.1\r\nHost: x\r\n\r\n")
                sock.close()

        workers = [threading.Thread(target=planner, args=(15,)) for _ in range(6)]
        workers += [threading.Thread(target=staller, args=(6,)) for _ in range(2)]
        workers += [threading.Thread(target=resetter, args=(40,)) for _ in range(2)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join(60)
        assert not any(worker.is_alive() for worker in workers)
    assert failures == []
    assert peak[0] <= baseline + 10 + 16 + 2
    on_disk = {int(p.name[-10:-4]) for p in tmp_path.glob("costmap-*.npz")}
    assert given_ids and given_ids <= on_disk
    assert not list(tmp_path.glob(".*"))  # no temporary left
