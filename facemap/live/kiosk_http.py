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
``GET``     ``/``         the kiosk's face in a browser (``facemap.web``): any screen
                          on the network can show it; ``/player.js``, ``/shaders.js``,
                          ``/face.json``, ``/ambient/K`` are its parts
``GET``     ``/events``   Server-Sent Events: ``speaking`` (with the mouth track),
                          ``stopped``, ``done``; ``/utterances/ID/audio`` its WAV
``GET``     ``/operator`` the queue and a text box that posts to ``/say``
``POST``    ``/login``    form field ``token``: sets the login cookie, 303 to ``/operator``
==========  ============  ==========================================================

With a token (``token=``, required beyond loopback) ``/say``, ``/stop``,
``/status`` and ``/operator`` need it, as ``Authorization: Bearer TOKEN`` or
the cookie ``/login`` sets (``HttpOnly``, ``SameSite=Strict``); otherwise they
answer 401 (the operator page with a login form).  The viewer page and its
feed are public.  Failed logins are limited per client address.  Cross-origin
requests get no CORS headers unless ``cors=ORIGIN`` names their origin.

Errors are JSON ``{"error": message}``: 400 bad JSON / missing, empty or
non-string text / unknown voice / bad rate, 404 unknown path, 405 wrong
method, 411 no Content-Length, 413 body or text too large, 429 queue full, 503 shutting down.

The server binds to loopback unless ``allow_remote`` is given, and then only
with a token: exposing the kiosk is a decision to make on purpose.
"""

from __future__ import annotations

import collections
import hmac
import ipaddress
import json
import queue
import re
import socket
import threading
import time
import urllib.parse
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from ..errors import FacemapError
from .kiosk import KioskError, KioskSession

__all__ = ["KioskServer", "BindError", "make_server", "check_bind", "check_token", "is_loopback", "MAX_BODY",
           "TOKEN_COOKIE", "MIN_TOKEN"]

#: Largest request body read, bytes (the text limit is the session's).
MAX_BODY = 64 * 1024
#: The login cookie's name.
TOKEN_COOKIE = "facemap_token"
#: Shortest token accepted, characters.
MIN_TOKEN = 12
# Failed logins (bad or missing token on a protected path) allowed per client address per minute.
_AUTH_FAILURES_PER_MIN = 30
# New idle chunks (about 0.1 s of work each) a client address may have computed per minute; a page
# needs one a minute.
_CHUNKS_PER_MIN = 6
# An idle /events stream gets a comment this often, so proxies and the page see it alive.
_HEARTBEAT_S = 15.0
_UTTERANCE_AUDIO = re.compile(r"^/utterances/(u\d{1,12})/audio$")
_AMBIENT_CHUNK = re.compile(r"^/ambient/(\d{1,9})$")
_ORIGIN = re.compile(r"^https?://[A-Za-z0-9.-]+(:\d{1,5})?$|^https?://\[[0-9A-Fa-f:]+\](:\d{1,5})?$")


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
        raise BindError(f"refusing to serve the kiosk API on {host!r}, which is reachable from other machines; "
                        "to do it, pass --allow-remote and a token (--token TOKEN or FACEMAP_TOKEN) that /say, "
                        "/stop, /status and the operator page will then need")


def check_token(host: str, token: str | None) -> None:
    """``BindError`` for a ``host`` beyond loopback without a token, or a token too short to guess at."""
    if token is not None and (not isinstance(token, str) or len(token) < MIN_TOKEN or not token.isprintable()
                              or any(ch.isspace() for ch in token)):
        raise BindError(f"the kiosk token must be at least {MIN_TOKEN} printable characters without spaces")
    if token is None and not is_loopback(host):
        raise BindError(f"serving the kiosk on {host!r} needs a token for /say, /stop and the operator page: "
                        "give --token TOKEN or set FACEMAP_TOKEN")


def check_origin(origin: str | None) -> None:
    """``BindError`` unless ``origin`` is None or one ``scheme://host[:port]`` (what a browser sends as Origin)."""
    if origin is not None and not _ORIGIN.match(origin):
        raise BindError(f"--cors takes one origin such as https://example.org or http://10.0.0.5:8080, got {origin!r}")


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

    def _send(self, status: int, body: dict, headers: dict | None = None) -> None:
        self._send_bytes(status, json.dumps(body).encode(), "application/json", headers)

    def _send_bytes(self, status: int, data: bytes, ctype: str, headers: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self._cors_headers()
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(data)

    def _cors_headers(self) -> None:
        # Only the one origin named by --cors may read the answers from its own pages.
        origin = self.headers.get("Origin")
        if self.server.cors is not None and origin == self.server.cors:
            self.send_header("Access-Control-Allow-Origin", origin)
            self.send_header("Vary", "Origin")

    # ---------------------------------------------------------------- auth

    def _token_given(self) -> str | None:
        auth = self.headers.get("Authorization", "")
        if auth[:7].lower() == "bearer ":
            return auth[7:].strip()
        for part in self.headers.get("Cookie", "").split(";"):
            k, _, v = part.strip().partition("=")
            if k == TOKEN_COOKIE:
                return urllib.parse.unquote(v)
        return None

    def _authorized(self) -> bool:
        token = self.server.token
        if token is None:
            return True
        given = self._token_given()
        return given is not None and hmac.compare_digest(given.encode("utf-8", "replace"), token.encode("utf-8"))

    def _refuse(self, *, page: bool = False) -> None:
        """401 (or 429 after too many failures from this address); the operator page gets a login form."""
        if not self.server.limits["auth"].allow(self.client_address[0]):
            self.close_connection = True
            self._error(HTTPStatus.TOO_MANY_REQUESTS, "too many failed logins; wait a minute")
            return
        hdr = {"WWW-Authenticate": 'Bearer realm="facemap kiosk"'}
        if page:
            self._send_bytes(HTTPStatus.UNAUTHORIZED, _login_page().encode(), "text/html; charset=utf-8",
                             dict(hdr, **{"X-Frame-Options": "DENY"}))
        else:
            self._error_h(HTTPStatus.UNAUTHORIZED, "this kiosk needs its token: send 'Authorization: Bearer TOKEN' "
                          "or log in at /operator", hdr)

    def _error_h(self, status: int, message: str, headers: dict) -> None:
        self._send(status, {"error": message}, headers)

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
        elif self._web_get(path):
            return
        elif path.startswith("/status") and not self._authorized():
            self._refuse()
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
        elif path == "/login":
            self._send_bytes(HTTPStatus.OK, _login_page().encode(), "text/html; charset=utf-8",
                             {"X-Frame-Options": "DENY"})
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}; see /health, /status, /say, /stop")

    # ------------------------------------------------------------ the web page

    def _web_get(self, path: str) -> bool:
        """Serve the browser player's paths (True if ``path`` was one of them)."""
        web = self.server.web
        if web is None:
            return False
        html, js = "text/html; charset=utf-8", "text/javascript; charset=utf-8"
        static = {"/": ("index.html", html), "/index.html": ("index.html", html), "/player.js": ("player.js", js),
                  "/shaders.js": ("shaders.js", js)}
        if path in static:
            name, ctype = static[path]
            if name == "index.html":
                web.prepare()
            self._send_bytes(HTTPStatus.OK, web.asset(name), ctype)
        elif path == "/operator":
            if not self._authorized():
                self._refuse(page=True)
            else:
                self._send_bytes(HTTPStatus.OK, web.asset("operator.html"), "text/html; charset=utf-8",
                                 {"X-Frame-Options": "DENY"})
        elif path == "/face.json":
            self._send_bytes(HTTPStatus.OK, web.feed.face_json(), "application/json")
        elif path == "/ambient":
            self._send(HTTPStatus.OK, web.feed.ambient_info())
        elif _AMBIENT_CHUNK.match(path):
            k = int(_AMBIENT_CHUNK.match(path).group(1))
            if not web.feed.cached_chunk(k) and not self.server.limits["chunks"].allow(self.client_address[0]):
                self._error(HTTPStatus.TOO_MANY_REQUESTS, "too many idle chunks asked for; wait a minute")
            else:
                self._send(HTTPStatus.OK, web.feed.ambient_chunk(k))
        elif _UTTERANCE_AUDIO.match(path):
            uid = _UTTERANCE_AUDIO.match(path).group(1)
            data = web.feed.audio(uid)
            if data is None:
                self._error(HTTPStatus.NOT_FOUND, f"no sound of {uid!r} (only the newest utterances keep theirs)")
            else:
                self._send_bytes(HTTPStatus.OK, data, "audio/wav")
        elif path == "/events":
            self._events(web.hub)
        else:
            return False
        return True

    def _events(self, hub) -> None:
        from ..web.stream import sse_message

        q = hub.subscribe()
        if q is None:
            self._error(HTTPStatus.SERVICE_UNAVAILABLE, f"{hub.max_streams} pages are already watching")
            return
        try:
            self.close_connection = True  # the stream is the rest of the connection
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self._cors_headers()
            self.send_header("Connection", "close")
            self.end_headers()
            self.wfile.write(b"retry: 1000\n" + sse_message("hello", {"face": self.server.web.feed.face_index}))
            self.wfile.flush()
            while True:
                try:
                    msg = q.get(timeout=_HEARTBEAT_S)
                except queue.Empty:
                    msg = b": alive\n\n"
                if msg is None:
                    return
                self.wfile.write(msg)
                self.wfile.flush()
        except OSError:  # the page went away
            return
        finally:
            hub.unsubscribe(q)

    def _login(self) -> None:
        n = self._length()
        if n is None:
            return
        form = urllib.parse.parse_qs(self.rfile.read(n).decode("utf-8", "replace")) if n else {}
        token = (form.get("token") or [""])[0]
        want = self.server.token
        if want is None:
            self._send_bytes(HTTPStatus.SEE_OTHER, b"", "text/plain", {"Location": "/operator"})
        elif hmac.compare_digest(token.encode("utf-8", "replace"), want.encode("utf-8")):
            cookie = (f"{TOKEN_COOKIE}={urllib.parse.quote(want, safe='')}; Path=/; HttpOnly; SameSite=Strict")
            self._send_bytes(HTTPStatus.SEE_OTHER, b"", "text/plain", {"Location": "/operator", "Set-Cookie": cookie})
        else:
            self._refuse(page=True)

    def _length(self) -> int | None:
        """The body's length (bounded), or None after sending the error."""
        try:
            n = int(self.headers.get("Content-Length", "0"))
            if n < 0:
                raise ValueError
        except ValueError:
            self.close_connection = True
            self._error(HTTPStatus.BAD_REQUEST, "bad Content-Length")
            return None
        if n > MAX_BODY:
            self.close_connection = True
            self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body is {n} bytes, over the limit of {MAX_BODY}")
            return None
        return n

    def do_OPTIONS(self) -> None:
        # a CORS preflight: answered for the one --cors origin, refused for any other
        self._drain()
        origin = self.headers.get("Origin")
        if self.server.cors is None or origin != self.server.cors:
            self._error(HTTPStatus.FORBIDDEN, "cross-origin requests are not allowed (see --cors)")
            return
        self._send_bytes(HTTPStatus.NO_CONTENT, b"", "text/plain", {
            "Access-Control-Allow-Methods": "GET, POST", "Access-Control-Allow-Headers": "Authorization, Content-Type",
            "Access-Control-Max-Age": "600"})

    def do_POST(self) -> None:
        s = self.server.session
        path = self.path.split("?", 1)[0].rstrip("/") or "/"
        if path == "/login" and self.server.web is not None:
            self._login()
            return
        if path in ("/say", "/stop") and not self._authorized():
            self._drain()
            self._refuse()
            return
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


def _login_page() -> str:
    return ("<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>facemap kiosk: log in</title>"
            "<style>body{font:16px system-ui,sans-serif;margin:3em auto;max-width:24em}"
            "input{font:inherit;padding:.3em;margin:.2em 0}</style></head><body><h1>facemap kiosk</h1>"
            "<form method=\"post\" action=\"/login\"><label>Token<br><input name=\"token\" type=\"password\" "
            "autocomplete=\"current-password\" required autofocus></label><br><button>Log in</button></form>"
            "</body></html>")


class _PerClient:
    """At most ``per_minute`` events per client address in any minute (thread-safe, bounded memory)."""

    def __init__(self, per_minute: int) -> None:
        self.per_minute = int(per_minute)
        self._seen: dict[str, collections.deque] = {}
        self._lock = threading.Lock()

    def allow(self, client: str) -> bool:
        """Count one event of ``client``; False once it has had ``per_minute`` this minute."""
        now = time.monotonic()
        with self._lock:
            d = self._seen.setdefault(client, collections.deque())
            while d and now - d[0] > 60.0:
                d.popleft()
            d.append(now)
            if len(self._seen) > 4096:  # bounded: forget the quiet ones
                for k in [k for k, v in self._seen.items() if not v or now - v[-1] > 60.0]:
                    del self._seen[k]
            return len(d) <= self.per_minute


class _Web:
    """The browser player's side of the server: static files, the face, the event feed."""

    def __init__(self, session) -> None:
        from ..web.export import asset_text, page_html
        from ..web.shaders_es import shaders_js
        from ..web.stream import EventHub, KioskFeed

        self.hub = EventHub()
        self.feed = KioskFeed(session, self.hub)
        self._assets = {"index.html": page_html().encode(), "player.js": asset_text("player.js").encode(),
                        "shaders.js": shaders_js().encode(), "operator.html": asset_text("operator.html").encode()}
        self._prepared = threading.Event()

    def prepare(self) -> None:
        """Start making the face's bundle (half a second for a large photo) and the first idle chunk on a
        thread of their own, once: called when a page is first asked for, whose scripts ask for them next."""
        if self._prepared.is_set():
            return
        self._prepared.set()

        def run() -> None:
            try:
                self.feed.face_json()
                self.feed.ambient_chunk(0)
            except Exception:  # noqa: BLE001 - the page's own request gets the error
                pass

        threading.Thread(target=run, name="kiosk-web-prepare", daemon=True).start()

    def asset(self, name: str) -> bytes:
        return self._assets[name]

    def close(self) -> None:
        self.hub.close()
        self.feed.detach()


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

    def __init__(self, session: KioskSession, host: str = "127.0.0.1", port: int = 8765, *, verbose: bool = False,
                 token: str | None = None, cors: str | None = None, web: bool = True):
        self.session = session
        self.verbose = verbose
        check_token("127.0.0.1", token)  # a given token must be a usable one, wherever it is served
        check_origin(cors)
        self.token = token
        self.cors = cors
        self.limits = {"auth": _PerClient(_AUTH_FAILURES_PER_MIN), "chunks": _PerClient(_CHUNKS_PER_MIN)}
        self.web = _Web(session) if web else None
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
        if self.web is not None:
            self.web.close()  # ends the /events streams, so their threads let go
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
                verbose: bool = False, token: str | None = None, cors: str | None = None,
                web: bool = True) -> KioskServer:
    """Check the address (``check_bind``, ``check_token``) and bind; call ``.start()`` to serve.

    ``port=0`` picks a free port (``server.url`` says which).  ``token``
    protects ``/say``, ``/stop``, ``/status`` and ``/operator`` (required
    beyond loopback); ``cors`` is the one origin whose pages may call the
    API; ``web`` serves the browser player at ``/``.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise BindError(f"port must be 0-65535, got {port!r}")
    check_bind(host, allow_remote)
    check_token(host, token)
    return KioskServer(session, host, port, verbose=verbose, token=token, cors=cors, web=web)
