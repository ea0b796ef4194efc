"""The kiosk's HTTP API (standard library ``http.server``), loopback by default.

==========  ============  ==========================================================
method      path          does
==========  ============  ==========================================================
``POST``    ``/say``      body ``{"text": str, "voice": str?, "rate": int?}``;
                          202 ``{"id": "u1", "queue": n}``
``GET``     ``/status``   state, current id, queue length, per-id states
``GET``     ``/status/ID``  one utterance (404 if unknown)
``POST``    ``/stop``     body optional ``{"clear": bool}``: interrupt the current
                          utterance (and cancel the waiting ones);
                          200 ``{"stopped": id|null, "cleared": [ids]}``
``GET``     ``/health``   200 ``{"ok": true, "audio": "audio"|"wall", ...}``
==========  ============  ==========================================================

Errors are JSON ``{"error": message}``: 400 bad JSON / missing, empty or
non-string text / unknown voice / bad rate, 404 unknown path, 405 wrong
method, 411 no Content-Length, 413 body or text too large, 429 queue full, 503 shutting down.

The server binds to loopback unless ``allow_remote`` is given: the API has no
authentication, so exposing it is a decision to make on purpose.
"""

from __future__ import annotations

import ipaddress
import json
import socket
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from ..errors import FacemapError
from .kiosk import KioskError, KioskSession

__all__ = ["KioskServer", "BindError", "make_server", "check_bind", "is_loopback", "MAX_BODY"]

#: Largest request body read, bytes (the text limit is the session's).
MAX_BODY = 64 * 1024


class BindError(FacemapError):
    """The address cannot be used (remote without ``--allow-remote``, port taken ...)."""


def is_loopback(host: str) -> bool:
    """True when every address ``host`` resolves to is a loopback address."""
    if host in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    addrs = {info[4][0] for info in infos}
    return bool(addrs) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addrs)


def check_bind(host: str, allow_remote: bool) -> None:
    """``BindError`` unless ``host`` is loopback or ``allow_remote`` is set."""
    if not allow_remote and not is_loopback(host):
        raise BindError(f"refusing to serve the kiosk API on {host!r}, which is reachable from other machines "
                        "(the API has no authentication); pass --allow-remote to do it anyway")


class _Handler(BaseHTTPRequestHandler):
    server: "KioskServer"
    protocol_version = "HTTP/1.1"
    server_version = "facemap-kiosk/1"
    # A client that opens a connection and sends nothing must not hold a thread forever.
    timeout = 10

    def log_message(self, fmt, *args) -> None:  # quiet unless asked: the kiosk's stderr is for its own news
        if self.server.verbose:
            super().log_message(fmt, *args)

    # ------------------------------------------------------------ helpers

    def _send(self, status: int, body: dict) -> None:
        data = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status: int, message: str) -> None:
        self._send(status, {"error": message})

    def _body(self, *, required: bool) -> dict | None:
        """The JSON object in the body; None when it is empty and not required.

        Sends the error response itself and returns ``False``-y sentinel
        ``_FAILED`` on failure.
        """
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            self.close_connection = True
            self._error(HTTPStatus.LENGTH_REQUIRED, "chunked bodies are not supported; send Content-Length")
            return _FAILED
        raw_len = self.headers.get("Content-Length")
        if raw_len is None:
            if required:
                self.close_connection = True
                self._error(HTTPStatus.LENGTH_REQUIRED, "Content-Length is required")
                return _FAILED
            return None
        try:
            n = int(raw_len)
            if n < 0:
                raise ValueError
        except ValueError:
            self.close_connection = True
            self._error(HTTPStatus.BAD_REQUEST, f"bad Content-Length {raw_len!r}")
            return _FAILED
        if n > MAX_BODY:
            # Do not read it; the connection is closed after the reply.
            self.close_connection = True
            self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body is {n} bytes, over the limit of {MAX_BODY}")
            return _FAILED
        data = self.rfile.read(n) if n else b""
        if not data:
            if required:
                self._error(HTTPStatus.BAD_REQUEST, "the body must be a JSON object")
                return _FAILED
            return None
        # Any Content-Type is read as JSON: ``curl -d`` sends form-urlencoded by default.
        try:
            obj = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            self._error(HTTPStatus.BAD_REQUEST, f"body is not valid JSON ({e})")
            return _FAILED
        except RecursionError:
            self._error(HTTPStatus.BAD_REQUEST, "body is not valid JSON (nested too deeply)")
            return _FAILED
        if not isinstance(obj, dict):
            self._error(HTTPStatus.BAD_REQUEST, f"body must be a JSON object, got {type(obj).__name__}")
            return _FAILED
        return obj

    # ------------------------------------------------------------- routes

    def do_GET(self) -> None:
        s = self.server.session
        path = self.path.split("?", 1)[0].rstrip("/") or "/"
        if path == "/health":
            h = s.health()
            self._send(HTTPStatus.OK if h["ok"] else HTTPStatus.SERVICE_UNAVAILABLE, h)
        elif path == "/status":
            self._send(HTTPStatus.OK, s.status())
        elif path.startswith("/status/"):
            d = s.utterance(path[len("/status/"):])
            if d is None:
                self._error(HTTPStatus.NOT_FOUND, f"no utterance {path[len('/status/'):]!r}")
            else:
                self._send(HTTPStatus.OK, d)
        elif path in ("/say", "/stop"):
            self._error(HTTPStatus.METHOD_NOT_ALLOWED, f"{path} takes POST")
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}; see /health, /status, /say, /stop")

    def do_POST(self) -> None:
        s = self.server.session
        path = self.path.split("?", 1)[0].rstrip("/") or "/"
        if path not in ("/say", "/stop"):
            self._drain()
            if path in ("/health", "/status") or path.startswith("/status/"):
                self._error(HTTPStatus.METHOD_NOT_ALLOWED, f"{path} takes GET")
            else:
                self._error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}")
            return
        body = self._body(required=path == "/say")
        if body is _FAILED:
            return
        try:
            if path == "/say":
                if "text" not in body:
                    raise _Bad("missing 'text': send {\"text\": \"what to say\"}")
                voice = body.get("voice")
                rate = body.get("rate")
                uid = s.say(body["text"], voice=voice, rate=rate, source="http")
                self._send(HTTPStatus.ACCEPTED, {"id": uid, "queue": s.status()["queue"]})
            else:
                clear = (body or {}).get("clear", False)
                if not isinstance(clear, bool):
                    raise _Bad(f"'clear' must be true or false, got {clear!r}")
                self._send(HTTPStatus.OK, s.stop(clear=clear))
        except _Bad as e:
            self._error(HTTPStatus.BAD_REQUEST, str(e))
        except KioskError as e:
            self._error(e.status, str(e))

    def _drain(self) -> None:
        # Read (a bounded) body so the connection stays in step for keep-alive.
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = 0
        if 0 < n <= MAX_BODY:
            self.rfile.read(n)
        elif n:
            self.close_connection = True

    def do_PUT(self) -> None:
        self._drain()
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "use GET or POST")

    do_DELETE = do_PATCH = do_PUT


class _Bad(Exception):
    pass


_FAILED = object()


class KioskServer(ThreadingHTTPServer):
    """A threading HTTP server bound to one ``KioskSession``.

    Attributes
    ----------
    session : KioskSession
    url : str
        ``http://host:port`` it listens on.
    """

    daemon_threads = True  # a stuck client never blocks shutdown
    allow_reuse_address = True

    def __init__(self, session: KioskSession, host: str = "127.0.0.1", port: int = 8765, *, verbose: bool = False):
        self.session = session
        self.verbose = verbose
        self.address_family = socket.AF_INET6 if ":" in host else socket.AF_INET
        try:
            super().__init__((host, port), _Handler)
        except OSError as e:
            raise BindError(f"cannot listen on {host}:{port} ({e.strerror or e})") from None
        h, p = self.server_address[:2]
        self.url = f"http://[{h}]:{p}" if ":" in h else f"http://{h}:{p}"
        self._thread: threading.Thread | None = None

    def start(self) -> "KioskServer":
        """Serve on a background thread."""
        self._thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="kiosk-http", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving and close the socket (idempotent)."""
        if self._thread is not None:
            self.shutdown()
            self._thread.join(timeout=5.0)
            self._thread = None
        self.server_close()

    def __enter__(self) -> "KioskServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_server(session: KioskSession, host: str = "127.0.0.1", port: int = 8765, *, allow_remote: bool = False,
                verbose: bool = False) -> KioskServer:
    """Check the address (``check_bind``) and bind; call ``.start()`` to serve.

    ``port=0`` picks a free port (``server.url`` says which).
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise BindError(f"port must be 0-65535, got {port!r}")
    check_bind(host, allow_remote)
    return KioskServer(session, host, port, verbose=verbose)
