"""The HTTP/JSON front of the cost-map service (:mod:`terrain_rl.planning.service`), on 127.0.0.1 by default.

In the paper the robot requests a cost map and waits for it; ``POST /scan`` is that request. Endpoints:

=========================  ===================================================================================
``GET  /health``           ``{"status": "ok", "maps": n, "scanning": bool, "waiting": requests}``
``POST /scan``             scan (hardware, emulator or simulator, as configured), build and store a cost map;
                           answers its metadata. Body: empty or ``{}`` (``{"timeout": s}`` to wait less).
``GET  /map``              the latest map's metadata as JSON (``/map.json`` too)
``GET  /map.npz``          the latest map as a :class:`~terrain_rl.costmap.CostMap` ``.npz``
``GET  /map.yaml``         Nav2 map_server YAML (``?mode=trinary|scale|raw``); its ``image`` is ``map.pgm``
                           (``map.png`` in scale mode), served by ``GET /map.pgm`` / ``GET /map.png``
``POST /plan``             ``{"start": [x, y], "goal": [x, y], "weight": w, "unknown": "lethal"|"free"|c,
                           "inflation": {...} | null, "smooth": false, "goal_tolerance": 0}`` → the plan on
                           the latest map (``success`` false with a ``status`` when no path exists; ``smooth``
                           shortcuts it into straight legs, whose ends are its ``corners``; ``goal_tolerance``
                           m: a blocked or unreachable goal is planned to the nearest reachable cell that near)
=========================  ===================================================================================

Every map endpoint takes ``?map_id=N`` to fetch an earlier map (from disk) and answers with an ``X-Map-Id``
header, so a YAML and its image can be fetched from the same map.

**Concurrency.** One scan at a time (the service's single-flight scan): a ``POST /scan`` that arrives while a
scan runs waits for that scan and gets its result. No request is dropped: each gets the map, or the scan's
error (502), or a timeout (504) while the scan goes on.

**Limits.** Request bodies over ``max_body`` bytes (default 64 KiB) get 413 unread, chunked bodies 411,
malformed JSON or wrongly typed fields 400 with a message, unknown paths 404, wrong methods 405 (HEAD
included, and methods no endpoint takes), malformed request lines and unknown HTTP versions 400, all as JSON
(never an HTML page, never a 5xx but 502/504 from the scan and 503 when busy). At most
``max_connections`` connections are served at once (each on its own thread); one more is answered 503 at once
and closed. A client that stalls (a request line, headers or a body that stops coming) is dropped after
``client_timeout`` seconds, so a few hundred stalled clients hold neither threads nor memory. A client hanging
up is logged in one line (only when verbose), never with a traceback. Answers never show the server's folders:
map files are named without their folder, and error texts lose the folders of any path in them. Binding an
address other than loopback requires a token, sent as ``Authorization: Bearer <token>`` (401 without it);
HTTP carries it in clear, so put the service behind TLS (a reverse proxy or an SSH tunnel) off the robot's own
network. IPv4 and IPv6 addresses bind alike (``::1`` is loopback).

**Why the standard library.** ``http.server.ThreadingHTTPServer`` is enough here: a handful of clients on one
robot, requests that are small JSON or a map of a few hundred kB, and the expensive part (the scan) serialised
by design. A framework (aiohttp, FastAPI + uvicorn) would add dependencies without removing any of this code:
the single-flight scan, the limits and the token check would still be ours.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import re
import socket
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

from .._json import json_default
from ..errors import InputError
from .export import MAP_MODES
from .inflation import Inflation
from .planner import PATH_COST_WEIGHT
from .service import DEFAULT_SCAN_TIMEOUT, CostMapService, MapRecord, ScanFailed

DEFAULT_MAX_BODY = 64 * 1024
DEFAULT_MAX_CONNECTIONS = 32
DEFAULT_CLIENT_TIMEOUT = 10.0
#: The folders of a path inside an error text ("/srv/maps/x.npz" → "x.npz"); a path needs two separators, so
#: that "POST /scan" or "3/4" stay as they are.
_FOLDERS = re.compile(r"(?:[A-Za-z]:)?[^\s/\\:'\"]*(?:[/\\][^\s/\\:'\"]+)+[/\\](?=[^\s/\\:'\"]+)")


def redact_paths(text: str) -> str:
    """``text`` with the folders of any path in it removed, so an answer does not show the server's layout."""
    return _FOLDERS.sub("", str(text))


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class HTTPError(Exception):
    def __init__(self, status: HTTPStatus, message: str, headers: dict | None = None):
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = headers or {}


def _is_loopback(host: str) -> bool:
    if host in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


_ROUTES = {
    "/health": ("GET",),
    "/scan": ("POST",),
    "/map": ("GET",),
    "/map.json": ("GET",),
    "/map.npz": ("GET",),
    "/map.yaml": ("GET",),
    "/map.pgm": ("GET",),
    "/map.png": ("GET",),
    "/plan": ("POST",),
}
#: The query parameters each endpoint reads (the others take theirs in the JSON body); any other is refused, so
#: a misspelt or misplaced one does not go silently unread.
_QUERY = {"/map": ("map_id",), "/map.json": ("map_id",), "/map.npz": ("map_id",),
          "/map.yaml": ("map_id", "mode"), "/map.pgm": ("map_id", "mode"), "/map.png": ("map_id", "mode")}

_PLAN_KEYS = {"start", "goal", "weight", "unknown", "inflation", "map_id", "smooth", "goal_tolerance"}
_INFLATION_KEYS = {"inflation_radius", "cost_scaling_factor", "inscribed_radius", "inflate_unknown"}


class _Handler(BaseHTTPRequestHandler):
    server: CostMapServer
    protocol_version = "HTTP/1.1"
    server_version = "terrain-rl-costmap/1"

    def setup(self):
        self.timeout = self.server.client_timeout  # the socket timeout: a stalled client is dropped
        super().setup()

    def log_message(self, format, *args):  # noqa: A002 - the base class's signature
        if self.server.verbose:
            super().log_message(format, *args)

    def send_error(self, code, message=None, explain=None):
        """The base class's errors (malformed request line, unknown method, headers too long) as JSON."""
        try:
            status = HTTPStatus(code)
        except ValueError:
            status = HTTPStatus.BAD_REQUEST
        headers = {}
        if status == HTTPStatus.NOT_IMPLEMENTED:  # a method no endpoint takes: the client's error, like any 405
            status, message = HTTPStatus.METHOD_NOT_ALLOWED, (f"unsupported method {self.command!r}; the "
                                                              "endpoints take GET and POST")
            headers["Allow"] = "GET, POST"
        elif status >= 500:  # e.g. 505: an HTTP version this server does not speak is a bad request too
            status = HTTPStatus.BAD_REQUEST
        self.close_connection = True
        if getattr(self, "request_version", "HTTP/0.9") == "HTTP/0.9":
            self.request_version = "HTTP/1.0"  # answer a malformed request line with a status line and headers
        if not hasattr(self, "command"):
            self.command = None
        text = message or explain or status.phrase
        self._send_json({"error": redact_paths(text), "status": int(status)}, status, headers)

    def do_HEAD(self):
        self._dispatch("HEAD")

    def do_GET(self):
        self._dispatch("GET")

    def do_POST(self):
        self._dispatch("POST")

    def do_PUT(self):
        self._dispatch("PUT")

    def do_DELETE(self):
        self._dispatch("DELETE")

    def _dispatch(self, method: str):
        try:
            url = urlsplit(self.path)
            route = url.path.rstrip("/") or "/"
            if route not in _ROUTES:
                raise HTTPError(HTTPStatus.NOT_FOUND, f"no endpoint {route}; see {', '.join(_ROUTES)}")
            if method not in _ROUTES[route]:
                raise HTTPError(HTTPStatus.METHOD_NOT_ALLOWED, f"{route} takes {', '.join(_ROUTES[route])}",
                                {"Allow": ", ".join(_ROUTES[route])})
            self._check_token()
            body = self._read_body() if method == "POST" else None
            query = parse_qs(url.query, keep_blank_values=True)
            unread = sorted(set(query) - set(_QUERY.get(route, ())))
            if unread:
                takes = (f"takes the query parameters {', '.join(_QUERY[route])}" if route in _QUERY else
                         "takes no query parameters" + (" (its fields go in the JSON body)" if method == "POST"
                                                        else ""))
                raise HTTPError(HTTPStatus.BAD_REQUEST, f"unknown query parameters {unread}; {route} {takes}")
            handler = getattr(self, "_route_" + route.strip("/").replace(".", "_"))
            handler(query, body)
        except HTTPError as exc:
            self._send_json({"error": redact_paths(exc.message), "status": int(exc.status)}, exc.status,
                            exc.headers)
        except (ConnectionError, TimeoutError):
            raise  # the client went away: nothing to answer (the server logs one line)
        except Exception as exc:  # noqa: BLE001 - the server must answer, not die
            print(f"terrain-rl serve: internal error on {self.command} {redact_paths(self.path)}: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)
            self._send_json({"error": f"internal error ({type(exc).__name__}); the server log has the details",
                             "status": 500}, HTTPStatus.INTERNAL_SERVER_ERROR)

    # -- request parts ------------------------------------------------------------------------------------------

    def _check_token(self):
        token = self.server.token
        if token is None:
            return
        header = self.headers.get("Authorization", "")
        if not header:
            raise HTTPError(HTTPStatus.UNAUTHORIZED, "missing token: send 'Authorization: Bearer <token>'",
                            {"WWW-Authenticate": "Bearer"})
        scheme, _, given = header.partition(" ")
        if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), token.encode()):
            raise HTTPError(HTTPStatus.UNAUTHORIZED, "invalid token", {"WWW-Authenticate": "Bearer"})

    def _read_body(self):
        if self.headers.get("Transfer-Encoding", "").lower() not in ("", "identity"):
            self.close_connection = True
            raise HTTPError(HTTPStatus.LENGTH_REQUIRED, "send the body with a Content-Length, not chunked")
        raw_length = self.headers.get("Content-Length")
        if raw_length is None:
            return None
        if not re.fullmatch(r"\s*\d{1,12}\s*", raw_length):
            self.close_connection = True
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"invalid Content-Length {raw_length!r}")
        length = int(raw_length)
        if length > self.server.max_body:
            # The body stays unread, so the connection cannot be reused.
            self.close_connection = True
            raise HTTPError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                            f"request body of {length} bytes exceeds the limit of {self.server.max_body}")
        if length == 0:
            return None
        data = self.rfile.read(length)
        if len(data) != length:
            self.close_connection = True
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"body ended after {len(data)} of {length} bytes")
        try:
            body = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"the body is not valid JSON ({exc})") from None
        if not isinstance(body, dict):
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"the body must be a JSON object, got {type(body).__name__}")
        return body

    def _map_record(self, query) -> MapRecord:
        map_id = None
        if "map_id" in query:
            raw = query["map_id"][-1]
            if not re.fullmatch(r"[0-9]{1,12}", raw):  # not str.isdigit: it takes "²", which int() refuses
                raise HTTPError(HTTPStatus.BAD_REQUEST, f"map_id must be a positive integer, got {raw!r}")
            map_id = int(raw)
        record = self.server.service.get_map(map_id)
        if record is None:
            if map_id is None:
                raise HTTPError(HTTPStatus.NOT_FOUND, "no map yet: POST /scan first")
            raise HTTPError(HTTPStatus.NOT_FOUND, f"no map with map_id {map_id}")
        return record

    def _mode(self, query, default="trinary") -> str:
        mode = query.get("mode", [default])[-1]
        if mode not in MAP_MODES:
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
        return mode

    # -- responses ------------------------------------------------------------------------------------------------

    def _send(self, payload: bytes, content_type: str, status=HTTPStatus.OK, headers: dict | None = None):
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(payload)))
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        if self.command != "HEAD":  # a HEAD answer has the headers of the answer, not its body
            self.wfile.write(payload)

    def _send_json(self, document, status=HTTPStatus.OK, headers: dict | None = None):
        payload = json.dumps(document, allow_nan=False, default=json_default).encode("utf-8")
        self._send(payload, "application/json", status, headers)

    # -- routes ---------------------------------------------------------------------------------------------------

    def _route_health(self, query, body):
        service = self.server.service
        self._send_json({"status": "ok", "maps": service.map_count, "scanning": service.scanning,
                         "waiting": service.waiting})

    def _route_scan(self, query, body):
        body = body or {}
        unknown = set(body) - {"timeout"}
        if unknown:
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"unknown fields {sorted(unknown)}; /scan takes 'timeout'")
        timeout = body.get("timeout", self.server.scan_timeout)
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout <= 3600:
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"timeout must be a number of seconds in (0, 3600], "
                            f"got {timeout!r}")
        try:
            record = self.server.service.request_scan(timeout=min(float(timeout), self.server.scan_timeout))
        except ScanFailed as exc:
            raise HTTPError(HTTPStatus.BAD_GATEWAY, f"the scan failed: {exc}") from None
        except TimeoutError as exc:
            raise HTTPError(HTTPStatus.GATEWAY_TIMEOUT, str(exc)) from None
        self._send_json(record.describe(), headers={"X-Map-Id": str(record.map_id)})

    def _route_map(self, query, body):
        record = self._map_record(query)
        self._send_json(record.describe(), headers={"X-Map-Id": str(record.map_id)})

    _route_map_json = _route_map

    def _route_map_npz(self, query, body):
        record = self._map_record(query)
        self._send(record.path.read_bytes(), "application/octet-stream",
                   headers={"X-Map-Id": str(record.map_id),
                            "Content-Disposition": f'attachment; filename="{record.path.name}"'})

    def _route_map_yaml(self, query, body):
        mode = self._mode(query)
        record = self._map_record(query)
        self._send(self.server.service.map_yaml(record, mode), "application/yaml",
                   headers={"X-Map-Id": str(record.map_id)})

    def _image(self, query, image_format: str):
        mode = self._mode(query, "scale" if image_format == "png" else "trinary")
        if mode == "scale" and image_format == "pgm":
            raise HTTPError(HTTPStatus.BAD_REQUEST, "scale mode needs alpha: fetch /map.png?mode=scale")
        record = self._map_record(query)
        payload = self.server.service.map_image(record, image_format, mode)
        content_type = "image/x-portable-graymap" if image_format == "pgm" else "image/png"
        self._send(payload, content_type, headers={"X-Map-Id": str(record.map_id)})

    def _route_map_pgm(self, query, body):
        self._image(query, "pgm")

    def _route_map_png(self, query, body):
        self._image(query, "png")

    def _route_plan(self, query, body):
        if not body:
            raise HTTPError(HTTPStatus.BAD_REQUEST, 'POST /plan needs a JSON body {"start": [x, y], "goal": [x, y]}')
        unknown_keys = set(body) - _PLAN_KEYS
        if unknown_keys:
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"unknown fields {sorted(unknown_keys)}; /plan takes "
                            f"{sorted(_PLAN_KEYS)}")
        for key in ("start", "goal"):
            value = body.get(key)
            if not (isinstance(value, list) and len(value) == 2 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
                raise HTTPError(HTTPStatus.BAD_REQUEST, f"'{key}' must be [x, y], two finite numbers in metres, "
                                f"got {value!r}")
        if "weight" in body and not (_is_number(body["weight"]) and body["weight"] >= 0):
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"weight must be a finite number ≥ 0, got {body['weight']!r}")
        if "unknown" in body and body["unknown"] not in ("lethal", "free") and not (
                _is_number(body["unknown"]) and 0 <= body["unknown"] <= 1):
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"unknown must be 'lethal', 'free' or a cost in [0, 1], got "
                            f"{body['unknown']!r}")
        if "smooth" in body and not isinstance(body["smooth"], bool):
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"smooth must be true or false, got {body['smooth']!r}")
        if "goal_tolerance" in body and not (_is_number(body["goal_tolerance"]) and body["goal_tolerance"] >= 0):
            raise HTTPError(HTTPStatus.BAD_REQUEST, f"goal_tolerance must be a finite number of metres ≥ 0, got "
                            f"{body['goal_tolerance']!r}")
        if "map_id" in body:
            if isinstance(body["map_id"], bool) or not isinstance(body["map_id"], int) or body["map_id"] < 0:
                raise HTTPError(HTTPStatus.BAD_REQUEST, f"map_id must be an integer ≥ 0, got {body['map_id']!r}")
            query = {"map_id": [str(body["map_id"])]}
        else:
            query = {}
        inflation = "default"
        if "inflation" in body:
            spec = body["inflation"]
            if spec is None:
                inflation = None
            elif isinstance(spec, dict) and set(spec) <= _INFLATION_KEYS:
                try:
                    inflation = Inflation(**spec)
                except (InputError, TypeError, ValueError) as exc:
                    raise HTTPError(HTTPStatus.BAD_REQUEST, f"bad inflation: {exc}") from None
            else:
                raise HTTPError(HTTPStatus.BAD_REQUEST, f"inflation must be null or an object with keys from "
                                f"{sorted(_INFLATION_KEYS)}, got {spec!r}")
        record = self._map_record(query)
        try:
            result = self.server.service.plan(record, body["start"], body["goal"],
                                              weight=body.get("weight", PATH_COST_WEIGHT),
                                              unknown=body.get("unknown", "lethal"), inflation=inflation,
                                              smooth=body.get("smooth", False),
                                              goal_tolerance=body.get("goal_tolerance", 0.0))
        except InputError as exc:
            raise HTTPError(HTTPStatus.BAD_REQUEST, str(exc)) from None
        document = result.to_dict()
        document["map_id"] = record.map_id
        self._send_json(document, headers={"X-Map-Id": str(record.map_id)})


class CostMapServer(ThreadingHTTPServer):
    """The HTTP front of a :class:`CostMapService`.

    Args:
        service: the service.
        host: address to bind (default loopback); any other needs ``token``.
        port: 0 for an ephemeral port (see :attr:`url`).
        token: required as ``Authorization: Bearer <token>`` on every request when set.
        max_body: largest request body in bytes.
        scan_timeout: longest a request waits for a scan, seconds.
        verbose: log each request to stderr.
        max_connections: connections served at once; more are answered 503 and closed.
        client_timeout: a client silent this long (s) mid-request is dropped.
    """

    daemon_threads = True
    allow_reuse_address = True
    # Enough for a burst of concurrent scan requests from several planners.
    request_queue_size = 64

    def __init__(self, service: CostMapService, host: str = "127.0.0.1", port: int = 0, *,
                 token: str | None = None, max_body: int = DEFAULT_MAX_BODY,
                 scan_timeout: float = DEFAULT_SCAN_TIMEOUT, verbose: bool = False,
                 max_connections: int = DEFAULT_MAX_CONNECTIONS, client_timeout: float = DEFAULT_CLIENT_TIMEOUT):
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise InputError(f"the port must be a whole number in 0 … 65535 (0 picks a free one), got {port!r}")
        if isinstance(max_connections, bool) or not isinstance(max_connections, int) or max_connections < 1:
            raise InputError(f"max_connections must be a whole number ≥ 1, got {max_connections!r}")
        if not (_is_number(client_timeout) and client_timeout > 0):
            raise InputError(f"client_timeout must be a positive number of seconds, got {client_timeout!r}")
        if token is not None and (not isinstance(token, str) or len(token) < 8):
            raise InputError("the token must be a string of at least 8 characters")
        if not _is_loopback(host) and token is None:
            raise InputError(f"binding {host!r} exposes the service beyond this machine: pass a token "
                             "(--token or TERRAIN_RL_TOKEN), or bind 127.0.0.1")
        if int(max_body) <= 0:
            raise InputError(f"max_body must be a positive number of bytes, got {max_body}")
        if not scan_timeout > 0:
            raise InputError(f"scan_timeout must be a positive number of seconds, got {scan_timeout}")
        self.service = service
        self.token = token
        self.max_body = int(max_body)
        self.scan_timeout = float(scan_timeout)
        self.verbose = verbose
        self.client_timeout = float(client_timeout)
        self.max_connections = max_connections
        self._slots = threading.BoundedSemaphore(max_connections)
        self.refused = 0
        if ":" in host:
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), _Handler)
        except socket.gaierror as exc:
            raise InputError(f"cannot bind {host!r}: not an address or host name of this machine ({exc})") from None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"

    def process_request(self, request, client_address):
        """One thread per connection, up to ``max_connections``; one more gets 503 and is closed."""
        if not self._slots.acquire(blocking=False):
            self.refused += 1
            self._refuse(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def _refuse(self, request) -> None:
        payload = json.dumps({"error": f"the server is serving {self.max_connections} connections; retry "
                                       "shortly", "status": 503}).encode()
        head = (f"HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nContent-Length: "
                f"{len(payload)}\r\nRetry-After: 1\r\nConnection: close\r\n\r\n").encode()
        try:
            request.settimeout(1.0)
            request.sendall(head + payload)
        except OSError:
            pass
        self.shutdown_request(request)

    def handle_error(self, request, client_address):
        """One log line, never a traceback: a client hanging up is routine (and only logged when verbose)."""
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            if self.verbose:
                print(f"terrain-rl serve: client {client_address[0]} hung up ({type(exc).__name__})",
                      file=sys.stderr)
            return
        print(f"terrain-rl serve: error serving {client_address[0]}: {type(exc).__name__}: {exc}", file=sys.stderr)

    def serve_in_thread(self) -> threading.Thread:
        thread = threading.Thread(target=self.serve_forever, name="terrain_rl_costmap_server", daemon=True)
        thread.start()
        return thread

    def server_close(self):
        super().server_close()
        self.service.close()
