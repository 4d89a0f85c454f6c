import http.client
import json
import math
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from planning_helpers import make_map

from terrain_rl import CostMap
from terrain_rl.errors import DeviceError, InputError
from terrain_rl.planning.export import expected_occupancy, load_nav2_map, to_occupancy_grid
from terrain_rl.planning.http import CostMapServer
from terrain_rl.planning.service import CostMapService

TOKEN = "s3cret-token-for-tests"
# Only a guard against a test that forgets to release a scan: nothing here waits that long when it passes.
HANG_GUARD_S = 120.0


def open_map():
    passable = np.ones((40, 50))
    passable[5:35, 25] = 0
    passable[0:3, 0:3] = np.nan
    cost = np.where(passable == 1, 0.2, np.where(passable == 0, 1.0, np.nan))
    return make_map(cost, passable)


class GatedSource:
    """A scan source held until the test releases it, then returns a map or fails part-way.

    It never goes on by a timeout of its own: a scan ends when the test says so, however loaded the machine."""

    def __init__(self):
        self.calls = 0
        self.release = threading.Event()
        self.fail_next = False
        self.lines_done = 0

    def __call__(self):
        self.calls += 1
        if not self.release.wait(HANG_GUARD_S):
            raise AssertionError("the test never released the scan")
        self.release.clear()
        if self.fail_next:
            self.fail_next = False
            self.lines_done = 0
            for _ in range(40):  # part of the 90 lines arrive, then the device stops answering
                self.lines_done += 1
            raise DeviceError(f"LMS200 stopped answering after {self.lines_done} of 90 lines")
        return open_map()


@pytest.fixture
def server(tmp_path):
    source = GatedSource()
    service = CostMapService(source, maps_dir=tmp_path / "maps")
    srv = CostMapServer(service, "127.0.0.1", 0, max_body=4096, scan_timeout=20)
    srv.serve_in_thread()
    srv.source = source
    yield srv
    source.release.set()
    srv.shutdown()
    srv.server_close()


def call(url, method="GET", body=None, headers=None, raw=None, timeout=20):
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    request = urllib.request.Request(url, data=data, method=method, headers=dict(headers or {}))
    if data is not None:
        request.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            return response.status, response.read(), dict(response.headers)
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), dict(exc.headers)


def wait_for(predicate, timeout=HANG_GUARD_S / 4):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def scan_concurrently(server, n):
    results = [None] * n

    def worker(i):
        results[i] = call(server.url + "/scan", "POST", {})

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(n)]
    for thread in threads:
        thread.start()
    assert wait_for(lambda: server.service.waiting == n), "not every request reached the scan"
    server.source.release.set()
    for thread in threads:
        thread.join(20)
    return results


def test_concurrent_scan_requests_share_one_scan(server, tmp_path):
    results = scan_concurrently(server, 8)
    assert server.source.calls == 1
    assert all(status == 200 for status, _, _ in results)
    ids = {json.loads(body)["map_id"] for _, body, _ in results}
    assert ids == {1}
    # the next request starts a new scan: none is answered with a stale map
    results = scan_concurrently(server, 3)
    assert server.source.calls == 2 and {json.loads(b)["map_id"] for _, b, _ in results} == {2}
    files = sorted((tmp_path / "maps").glob("costmap-*.npz"))
    assert len(files) == 2 and files[0].name.endswith("-000001.npz")
    assert CostMap.load(files[1]).metadata["map_id"] == 2


def test_fetch_map_in_every_form_and_plan(server, tmp_path):
    scan_concurrently(server, 1)
    status, body, headers = call(server.url + "/map")
    meta = json.loads(body)
    assert status == 200 and meta["map_id"] == 1 and headers["X-Map-Id"] == "1"
    assert meta["summary"]["impassable"] == 30
    status, body, _ = call(server.url + "/map.npz")
    (tmp_path / "got.npz").write_bytes(body)
    got = CostMap.load(tmp_path / "got.npz")
    assert np.array_equal(got.passable, open_map().passable, equal_nan=True)
    for mode, image in (("trinary", "map.pgm"), ("raw", "map.pgm"), ("scale", "map.png")):
        status, text, _ = call(server.url + f"/map.yaml?mode={mode}")
        folder = tmp_path / mode
        folder.mkdir()
        (folder / "map.yaml").write_bytes(text)
        status, pixels, _ = call(server.url + f"/{image}?mode={mode}")
        assert status == 200
        (folder / image).write_bytes(pixels)
        loaded = load_nav2_map(folder / "map.yaml")
        assert np.array_equal(loaded.array, expected_occupancy(to_occupancy_grid(open_map()).array, mode))
    status, body, _ = call(server.url + "/plan", "POST", {"start": [0.5, 2.0], "goal": [4.5, 2.0],
                                                         "inflation": None, "weight": 1.0})
    plan = json.loads(body)
    assert status == 200 and plan["success"] and plan["map_id"] == 1
    assert plan["cost"] == pytest.approx(plan["length"] * 1.2)
    assert len(plan["path"]) > 10
    assert plan["corners"] == plan["path"]  # a grid plan's corners are its cells
    status, body, _ = call(server.url + "/plan", "POST", {"start": [0.5, 2.0], "goal": [4.5, 2.0],
                                                         "inflation": None, "weight": 1.0, "smooth": True})
    smooth = json.loads(body)
    assert status == 200 and smooth["success"]
    assert smooth["length"] <= plan["length"] + 1e-9 and smooth["cost"] <= plan["cost"] + 1e-9
    assert len(smooth["corners"]) < len(plan["corners"]) and smooth["corners"][0] == smooth["path"][0]
    status, body, _ = call(server.url + "/plan", "POST", {"start": [2.55, 2.0], "goal": [4.5, 2.0],
                                                         "inflation": None})
    assert status == 200 and json.loads(body)["status"] == "start_blocked"
    # a goal on the wall: blocked, unless a tolerance lets the plan end beside it
    on_wall = {"start": [0.5, 2.0], "goal": [2.55, 2.0], "inflation": None}
    status, body, _ = call(server.url + "/plan", "POST", on_wall)
    assert status == 200 and json.loads(body)["status"] == "goal_blocked"
    status, body, _ = call(server.url + "/plan", "POST", {**on_wall, "goal_tolerance": 0.3})
    beside = json.loads(body)
    assert status == 200 and beside["success"] and "from the goal" in beside["message"]
    assert 0 < math.dist(beside["path"][-1], [2.55, 2.0]) <= 0.3


def test_malformed_requests_get_4xx_with_a_message(server):
    status, body, _ = call(server.url + "/map")
    assert status == 404 and "POST /scan" in json.loads(body)["error"]
    cases = [
        ("/scan", "POST", b"{not json", 400, "not valid JSON"),
        ("/scan", "POST", b"[1, 2]", 400, "JSON object"),
        ("/scan", "POST", b'{"lines": 90}', 400, "unknown fields"),
        ("/scan", "POST", b'{"timeout": -1}', 400, "timeout"),
        ("/plan", "POST", b'{"start": [0, 0]}', 400, "goal"),
        ("/plan", "POST", b'{"start": [0, "x"], "goal": [1, 1]}', 400, "start"),
        ("/plan", "POST", b'{"start": [0, 0], "goal": [1, 1], "inflation": {"radius": 1}}', 400, "inflation"),
        ("/plan", "POST", b'{"start": [0, 0], "goal": [1, 1], "smooth": "yes"}', 400, "smooth must be true or false"),
        ("/plan", "POST", b'{"start": [0, 0], "goal": [1, 1], "goal_tolerance": -1}', 400, "goal_tolerance"),
        ("/nowhere", "GET", None, 404, "no endpoint"),
        ("/scan", "GET", None, 405, "POST"),
        ("/map.yaml?mode=fancy", "GET", None, 400, "mode"),
        ("/map?map_id=abc", "GET", None, 400, "map_id"),
        # a query parameter no endpoint reads is refused, not left silently unread
        ("/scan?timeout=5", "POST", b"{}", 400, "/scan takes no query parameters (its fields go in the JSON body)"),
        ("/map?mapid=1", "GET", None, 400, "unknown query parameters ['mapid']; /map takes the query parameters "
                                           "map_id"),
        ("/map.png?mode=scale&dpi=300", "GET", None, 400, "['dpi']; /map.png takes the query parameters map_id, mode"),
        ("/health?verbose", "GET", None, 400, "/health takes no query parameters"),
    ]
    for path, method, raw, expected, words in cases:
        status, body, headers = call(server.url + path, method, raw=raw)
        assert status == expected, (path, raw, body)
        assert words in json.loads(body)["error"], (path, body)
    assert server.source.calls == 0  # nothing malformed reached the scanner


def test_oversized_bodies_are_refused_unread(server):
    status, body, _ = call(server.url + "/plan", "POST", raw=b'{"start": [' + b" " * 5000 + b"0, 0]}")
    assert status == 413 and "exceeds the limit of 4096" in json.loads(body)["error"]
    host, port = server.server_address[:2]
    connection = http.client.HTTPConnection(host, port, timeout=10)
    connection.putrequest("POST", "/scan")
    connection.putheader("Content-Length", str(10**9))  # announced, never sent
    connection.endheaders()
    response = connection.getresponse()
    assert response.status == 413 and response.getheader("Connection") == "close"
    connection.close()
    connection = http.client.HTTPConnection(host, port, timeout=10)
    connection.putrequest("POST", "/scan")
    connection.putheader("Transfer-Encoding", "chunked")
    connection.endheaders()
    assert connection.getresponse().status == 411
    connection.close()
    assert server.source.calls == 0


def test_a_scan_failing_midway_reaches_every_waiter_and_keeps_the_last_map(server):
    scan_concurrently(server, 1)
    server.source.fail_next = True
    results = scan_concurrently(server, 4)
    assert server.source.calls == 2
    for status, body, _ in results:
        assert status == 502
        assert "DeviceError: LMS200 stopped answering after 40 of 90 lines" in json.loads(body)["error"]
    status, body, _ = call(server.url + "/map")
    assert status == 200 and json.loads(body)["map_id"] == 1  # the last good map is still served
    status, body, _ = call(server.url + "/health")
    assert json.loads(body) == {"status": "ok", "maps": 1, "scanning": False, "waiting": 0}
    results = scan_concurrently(server, 1)  # the service recovers
    assert results[0][0] == 200 and json.loads(results[0][1])["map_id"] == 2


def test_a_slow_scan_times_out_with_504_and_still_completes(server):
    # The scan is held until released below, so the request's 0.2 s wait runs out whatever the load.
    status, body, _ = call(server.url + "/scan", "POST", {"timeout": 0.2})
    assert status == 504 and "still running after 0.2 s" in json.loads(body)["error"]
    assert wait_for(lambda: server.source.calls == 1), "the scan never started"
    assert server.service.scanning and server.service.waiting == 0
    # The scan goes on: a request arriving now joins it, and gets its map when it completes.
    results = scan_concurrently(server, 1)
    assert results[0][0] == 200 and json.loads(results[0][1])["map_id"] == 1
    assert server.source.calls == 1 and server.service.scans_started == 1 and server.service.map_count == 1
    assert call(server.url + "/map")[0] == 200


def test_token_is_required_when_set(tmp_path):
    service = CostMapService(lambda: open_map(), maps_dir=tmp_path / "maps")
    srv = CostMapServer(service, "127.0.0.1", 0, token=TOKEN)
    srv.serve_in_thread()
    try:
        status, body, headers = call(srv.url + "/health")
        assert status == 401 and "missing token" in json.loads(body)["error"]
        assert headers["WWW-Authenticate"] == "Bearer"
        status, body, _ = call(srv.url + "/scan", "POST", {}, headers={"Authorization": "Bearer wrong-token-xx"})
        assert status == 401 and "invalid token" in json.loads(body)["error"]
        assert service.scans_started == 0
        status, body, _ = call(srv.url + "/scan", "POST", {}, headers={"Authorization": f"Bearer {TOKEN}"})
        assert status == 200 and json.loads(body)["map_id"] == 1
    finally:
        srv.shutdown()
        srv.server_close()


def test_non_loopback_needs_a_token(tmp_path):
    service = CostMapService(lambda: open_map(), maps_dir=tmp_path / "maps")
    with pytest.raises(InputError, match="token"):
        CostMapServer(service, "0.0.0.0", 0)
    with pytest.raises(InputError, match="token"):
        CostMapServer(service, "192.168.1.20", 0)
    service.close()


def test_synthetic_source_builds_cost_maps_from_points(tmp_path):
    service = CostMapService("synthetic", maps_dir=tmp_path / "maps", seed=3, costmap_kwargs={"cells": 40})
    first = service.request_scan(timeout=60)
    second = service.request_scan(timeout=60)
    service.close()
    assert first.cost_map.grid.shape == (40, 40) and first.cost_map.summary()["impassable"] > 0
    assert (first.map_id, second.map_id) == (1, 2)
    assert not np.array_equal(first.cost_map.layers["elevation"], second.cost_map.layers["elevation"],
                              equal_nan=True)
    with pytest.raises(InputError, match="unknown scan source"):
        CostMapService("lidar-on-the-moon")


def test_simulator_source_scans_the_simulated_lms200(tmp_path):
    service = CostMapService("simulator", maps_dir=tmp_path / "maps", seed=1)
    try:
        record = service.request_scan(timeout=120)
    finally:
        service.close()
    summary = record.cost_map.summary()
    assert summary["points_used"] > 1000 and summary["passable"] > 0
    assert "simulated LMS200" in record.source
