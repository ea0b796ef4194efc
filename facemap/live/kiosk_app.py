"""The kiosk's HTTP API as an ASGI app (Starlette): routes, token auth, limits, CORS, the event stream;
and the HTTP protocol uvicorn serves it with (h11, with its parse errors in the API's JSON).

The routes, answers and limits are those ``facemap.live.kiosk_http``
documents; this module builds the app, and the server there runs it on
uvicorn.  The session's own calls (``say``, ``stop``, ``status``, ``health``)
take its lock for a moment and are made on the event loop: a hop to the
thread pool and back costs more than they do, and ``/say`` is the path the
mouth waits on (a voice ``/say`` has not seen before is tried once with
espeak-ng, a few milliseconds).  What takes longer (the face's bundle, an
idle chunk, a WAV) runs on the thread pool.  ``/events`` waits for its
stream's next message on a thread of its own (a bounded number of them), so
a page that goes away is let go at once.
"""

from __future__ import annotations

import json
import logging
import queue
import re
import sys
import threading
import urllib.parse
from collections.abc import Awaitable, Callable, MutableMapping
from http import HTTPStatus
from typing import Any

import anyio
import anyio.to_thread
import h11
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import Response, StreamingResponse
from starlette.routing import Route
from uvicorn.protocols.http.h11_impl import H11Protocol

from .kiosk import KioskError
from .kiosk_guard import MAX_BODY, TOKEN_COOKIE, PerClient, authorized, same_token

__all__ = ["build_app", "WebSide", "KioskProtocol", "LOG", "AUTH_FAILURES_PER_MIN", "CHUNKS_PER_MIN", "HEARTBEAT_S"]

#: Failed logins (bad or missing token on a protected path) allowed per client address per minute.
AUTH_FAILURES_PER_MIN = 30
#: New idle chunks (about 0.1 s of work each) a client address may have computed per minute; a page
#: needs one a minute.
CHUNKS_PER_MIN = 6
#: An idle ``/events`` stream gets a comment this often, so proxies and the page see it alive, seconds.
HEARTBEAT_S = 15.0
#: The server's news (a refused request, an error in a handler, the access log with ``verbose``); quiet
#: unless a handler is added: the kiosk's stderr is for its own news.
LOG = logging.getLogger("facemap.kiosk.http")
LOG.addHandler(logging.NullHandler())
LOG.setLevel(logging.INFO)
_HTML = "text/html; charset=utf-8"
_JS = "text/javascript; charset=utf-8"
_CLOSE = {"Connection": "close"}
_FRAME_DENY = {"X-Frame-Options": "DENY"}
_STATIC = {"/": ("index.html", _HTML), "/index.html": ("index.html", _HTML), "/player.js": ("player.js", _JS),
           "/shaders.js": ("shaders.js", _JS)}
_UTTERANCE = re.compile(r"^u[0-9]{1,12}$")
_Scope = MutableMapping[str, Any]
_Asgi = Callable[[_Scope, Callable[[], Awaitable[Any]], Callable[[Any], Awaitable[None]]], Awaitable[None]]


def _bytes(status: int, data: bytes, ctype: str, headers: dict[str, str] | None = None) -> Response:
    h = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"}
    h.update(headers or {})
    return Response(data, status_code=status, media_type=ctype, headers=h)


def _json(status: int, body: object, headers: dict[str, str] | None = None) -> Response:
    return _bytes(status, json.dumps(body).encode(), "application/json", headers)


def _error(status: int, message: str, headers: dict[str, str] | None = None) -> Response:
    return _json(status, {"error": message}, headers)


def _login_page() -> bytes:
    return ("<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>facemap kiosk: log in</title>"
            "<style>body{font:16px system-ui,sans-serif;margin:3em auto;max-width:24em}"
            "input{font:inherit;padding:.3em;margin:.2em 0}</style></head><body><h1>facemap kiosk</h1>"
            "<form method=\"post\" action=\"/login\"><label>Token<br><input name=\"token\" type=\"password\" "
            "autocomplete=\"current-password\" required autofocus></label><br><button>Log in</button></form>"
            "</body></html>").encode()


class WebSide:
    """The browser player's side of the server: static files, the face, the event feed.

    Parameters
    ----------
    session : KioskSession
        The session whose face and utterances the pages show.
    """

    def __init__(self, session: Any) -> None:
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
        """One of the page's files, as served."""
        return self._assets[name]

    def close(self) -> None:
        """End the event streams and give the session its ``on_event`` back."""
        self.hub.close()
        self.feed.detach()


class _Edge:
    """ASGI middleware in front of the routes: one path per route (``/say/`` is ``/say``), the CORS rule.

    Only the one origin named by ``cors`` may read the answers from its own pages: its requests get
    ``Access-Control-Allow-Origin``, and its preflights (``OPTIONS``, any path) a 204; any other
    preflight is refused with 403.
    """

    def __init__(self, app: _Asgi, cors: str | None) -> None:
        self.app = app
        self.cors = cors

    async def __call__(self, scope: _Scope, receive: Callable[[], Awaitable[Any]],
                       send: Callable[[Any], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        scope["path"] = scope["path"].rstrip("/") or "/"
        origin = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"origin"), None)
        allowed = self.cors is not None and origin == self.cors
        extra = [(b"access-control-allow-origin", str(origin).encode("latin-1")), (b"vary", b"Origin")] \
            if allowed else []

        async def send_edge(message: Any) -> None:
            if message["type"] == "http.response.start":
                message = dict(message, headers=_cased(list(message.get("headers", [])) + extra))
            await send(message)

        if scope["method"] == "OPTIONS":
            if not allowed:
                resp = _error(HTTPStatus.FORBIDDEN, "cross-origin requests are not allowed (see --cors)")
            else:
                resp = _bytes(HTTPStatus.NO_CONTENT, b"", "text/plain", {
                    "Access-Control-Allow-Methods": "GET, POST",
                    "Access-Control-Allow-Headers": "Authorization, Content-Type", "Access-Control-Max-Age": "600"})
            await resp(scope, receive, send_edge)
            return
        await self.app(scope, receive, send_edge)


def _cased(headers: list[tuple[bytes, bytes]]) -> list[tuple[bytes, bytes]]:
    """The headers with their names in the usual ``Content-Type`` case (Starlette lowers them; clients that
    read headers into a plain dict look them up in that case)."""
    return [(b"-".join(part[:1].upper() + part[1:] for part in k.split(b"-")), v) for k, v in headers]


class _Api:
    """The route handlers, bound to one session, its token, its limits and (maybe) its web side."""

    def __init__(self, session: Any, *, token: str | None, web: WebSide | None) -> None:
        self.session = session
        self.token = token
        self.web = web
        self.auth_failures = PerClient(AUTH_FAILURES_PER_MIN)
        self.chunks = PerClient(CHUNKS_PER_MIN)
        # threads that wait on /events streams: at most one per open stream (EventHub caps those)
        self.stream_threads = anyio.CapacityLimiter(web.hub.max_streams + 1 if web is not None else 1)

    # ----------------------------------------------------------------- auth

    def _client(self, request: Request) -> str:
        return request.client.host if request.client is not None else "?"

    def _authorized(self, request: Request) -> bool:
        return authorized(self.token, request.headers)

    def _refuse(self, request: Request, *, page: bool = False) -> Response:
        """401 (or 429 after too many failures from this address); the operator page gets a login form."""
        if not self.auth_failures.allow(self._client(request)):
            return _error(HTTPStatus.TOO_MANY_REQUESTS, "too many failed logins; wait a minute", _CLOSE)
        hdr = {"WWW-Authenticate": 'Bearer realm="facemap kiosk"'}
        if page:
            return _bytes(HTTPStatus.UNAUTHORIZED, _login_page(), _HTML, dict(hdr, **_FRAME_DENY))
        return _error(HTTPStatus.UNAUTHORIZED, "this kiosk needs its token: send 'Authorization: Bearer TOKEN' "
                      "or log in at /operator", hdr)

    # ----------------------------------------------------------------- bodies

    @staticmethod
    def _length(request: Request, *, required: bool) -> int | Response | None:
        """The body's declared length (bounded); None when there is none and none is required; else the error."""
        if "chunked" in request.headers.get("transfer-encoding", "").lower():
            return _error(HTTPStatus.LENGTH_REQUIRED, "chunked bodies are not supported; send Content-Length", _CLOSE)
        raw = request.headers.get("content-length")
        if raw is None:
            return _error(HTTPStatus.LENGTH_REQUIRED, "Content-Length is required", _CLOSE) if required else None
        if not raw.isdigit():  # the protocol layer refuses these first; kept for any other server
            return _error(HTTPStatus.BAD_REQUEST, f"bad Content-Length {raw!r}", _CLOSE)
        n = int(raw)
        if n > MAX_BODY:  # not read: the connection is closed after the answer
            return _error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body is {n} bytes, over the limit of {MAX_BODY}",
                          _CLOSE)
        return n

    async def _json_body(self, request: Request, *, required: bool) -> dict[str, Any] | Response | None:
        """The JSON object in the body; None when it is empty and not required; else the error to send."""
        n = self._length(request, required=required)
        if isinstance(n, Response):
            return n
        data = await request.body() if n else b""
        if not data:
            return _error(HTTPStatus.BAD_REQUEST, "the body must be a JSON object") if required else None
        # Any Content-Type is read as JSON: ``curl -d`` sends form-urlencoded by default.
        try:
            obj = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            return _error(HTTPStatus.BAD_REQUEST, f"body is not valid JSON ({e})")
        except RecursionError:
            return _error(HTTPStatus.BAD_REQUEST, "body is not valid JSON (nested too deeply)")
        if not isinstance(obj, dict):
            return _error(HTTPStatus.BAD_REQUEST, f"body must be a JSON object, got {type(obj).__name__}")
        return obj

    # ----------------------------------------------------------------- the API

    async def health(self, request: Request) -> Response:
        h = self.session.health()
        return _json(HTTPStatus.OK if h["ok"] else HTTPStatus.SERVICE_UNAVAILABLE, h)

    async def status(self, request: Request) -> Response:
        if not self._authorized(request):
            return self._refuse(request)
        return _json(HTTPStatus.OK, self.session.status())

    async def utterance(self, request: Request) -> Response:
        if not self._authorized(request):
            return self._refuse(request)
        uid = request.path_params["uid"]
        d = self.session.utterance(uid)
        return _error(HTTPStatus.NOT_FOUND, f"no utterance {uid!r}") if d is None else _json(HTTPStatus.OK, d)

    async def say(self, request: Request) -> Response:
        if not self._authorized(request):
            return self._refuse(request)
        body = await self._json_body(request, required=True)
        if isinstance(body, Response):
            return body
        body = body or {}  # (required: an empty body was answered above)
        if "text" not in body:
            return _error(HTTPStatus.BAD_REQUEST, "missing 'text': send {\"text\": \"what to say\"}")

        def say() -> dict[str, Any]:  # (on the loop: see the module's docstring)
            uid = self.session.say(body["text"], voice=body.get("voice"), rate=body.get("rate"), source="http")
            return {"id": uid, "queue": self.session.status()["queue"]}

        try:
            return _json(HTTPStatus.ACCEPTED, say())
        except KioskError as e:
            return _error(e.status, str(e))

    async def stop(self, request: Request) -> Response:
        if not self._authorized(request):
            return self._refuse(request)
        body = await self._json_body(request, required=False)
        if isinstance(body, Response):
            return body
        clear = (body or {}).get("clear", False)
        if not isinstance(clear, bool):
            return _error(HTTPStatus.BAD_REQUEST, f"'clear' must be true or false, got {clear!r}")
        try:
            return _json(HTTPStatus.OK, self.session.stop(clear=clear))
        except KioskError as e:
            return _error(e.status, str(e))

    async def login_page(self, request: Request) -> Response:
        return _bytes(HTTPStatus.OK, _login_page(), _HTML, _FRAME_DENY)

    async def login(self, request: Request) -> Response:
        if self.web is None:
            return _error(HTTPStatus.NOT_FOUND, "no such endpoint '/login'")
        n = self._length(request, required=False)
        if isinstance(n, Response):
            return n
        form = urllib.parse.parse_qs((await request.body()).decode("utf-8", "replace")) if n else {}
        token = (form.get("token") or [""])[0]
        if self.token is None:
            return _bytes(HTTPStatus.SEE_OTHER, b"", "text/plain", {"Location": "/operator"})
        if same_token(token, self.token):
            cookie = f"{TOKEN_COOKIE}={urllib.parse.quote(self.token, safe='')}; Path=/; HttpOnly; SameSite=Strict"
            return _bytes(HTTPStatus.SEE_OTHER, b"", "text/plain", {"Location": "/operator", "Set-Cookie": cookie})
        return self._refuse(request, page=True)

    # ----------------------------------------------------------------- the web page

    def _web(self) -> WebSide:
        if self.web is None:  # the web routes exist only with a web side
            raise HTTPException(HTTPStatus.NOT_FOUND)
        return self.web

    async def static(self, request: Request) -> Response:
        web = self._web()
        name, ctype = _STATIC[request.url.path.rstrip("/") or "/"]
        if name == "index.html":
            web.prepare()
        return _bytes(HTTPStatus.OK, web.asset(name), ctype)

    async def operator(self, request: Request) -> Response:
        web = self._web()
        if not self._authorized(request):
            return self._refuse(request, page=True)
        return _bytes(HTTPStatus.OK, web.asset("operator.html"), _HTML, _FRAME_DENY)

    async def face_json(self, request: Request) -> Response:
        return _bytes(HTTPStatus.OK, await run_in_threadpool(self._web().feed.face_json), "application/json")

    async def ambient(self, request: Request) -> Response:
        return _json(HTTPStatus.OK, self._web().feed.ambient_info())

    async def ambient_chunk(self, request: Request) -> Response:
        feed = self._web().feed
        raw = request.path_params["k"]
        if not (raw.isdigit() and raw.isascii() and len(raw) <= 9):
            return await self.not_found(request, HTTPException(HTTPStatus.NOT_FOUND))
        k = int(raw)
        if not feed.cached_chunk(k) and not self.chunks.allow(self._client(request)):
            return _error(HTTPStatus.TOO_MANY_REQUESTS, "too many idle chunks asked for; wait a minute")
        return _json(HTTPStatus.OK, await run_in_threadpool(feed.ambient_chunk, k))

    async def audio(self, request: Request) -> Response:
        uid = request.path_params["uid"]
        if _UTTERANCE.match(uid) is None:
            return await self.not_found(request, HTTPException(HTTPStatus.NOT_FOUND))
        data = await run_in_threadpool(self._web().feed.audio, uid)
        if data is None:
            return _error(HTTPStatus.NOT_FOUND, f"no sound of {uid!r} (only the newest utterances keep theirs)")
        return _bytes(HTTPStatus.OK, data, "audio/wav")

    async def events(self, request: Request) -> Response:
        from ..web.stream import sse_message

        web = self._web()
        q = web.hub.subscribe()
        if q is None:
            return _error(HTTPStatus.SERVICE_UNAVAILABLE, f"{web.hub.max_streams} pages are already watching")

        def next_message() -> bytes | None:
            try:
                return q.get(timeout=HEARTBEAT_S)
            except queue.Empty:
                return b": alive\n\n"

        async def stream() -> Any:
            try:
                yield b"retry: 1000\n" + sse_message("hello", {"face": web.feed.face_index})
                while True:
                    msg = await anyio.to_thread.run_sync(next_message, abandon_on_cancel=True,
                                                         limiter=self.stream_threads)
                    if msg is None:  # the hub closed, or dropped a stream that fell behind
                        return
                    yield msg
            finally:
                web.hub.unsubscribe(q)

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-store"})

    # ----------------------------------------------------------------- wrong paths and methods

    async def not_found(self, request: Request, exc: Exception) -> Response:
        path, method = request.url.path.rstrip("/") or "/", request.method
        if method in ("PUT", "DELETE", "PATCH"):
            return _error(HTTPStatus.METHOD_NOT_ALLOWED, "use GET or POST")
        if method == "GET":
            return _error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}; see /health, /status, /say, /stop")
        return _error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}")

    async def wrong_method(self, request: Request, exc: Exception) -> Response:
        path, method = request.url.path.rstrip("/") or "/", request.method
        if method == "POST":
            if path in ("/health", "/status") or path.startswith("/status/"):
                return _error(HTTPStatus.METHOD_NOT_ALLOWED, f"{path} takes GET")
            return _error(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}")
        if method == "GET" and path in ("/say", "/stop"):
            return _error(HTTPStatus.METHOD_NOT_ALLOWED, f"{path} takes POST")
        return _error(HTTPStatus.METHOD_NOT_ALLOWED, "use GET or POST")

    async def failed(self, request: Request, exc: Exception) -> Response:
        # a fault of the kiosk's, not of the request: said on stderr (the kiosk's own news), one line
        print(f"facemap kiosk: error answering {request.method} {request.url.path}: {type(exc).__name__}: "
              f"{' '.join(str(exc).split())}", file=sys.stderr, flush=True)
        return _error(HTTPStatus.INTERNAL_SERVER_ERROR, f"the kiosk failed to answer ({type(exc).__name__})", _CLOSE)


class KioskProtocol(H11Protocol):
    """uvicorn's h11 protocol, with our logger and a JSON 400 for what the HTTP parser refuses."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.logger = LOG
        self.access_logger = LOG
        self.access_log = bool(kwargs["config"].access_log)

    def send_400_response(self, msg: str) -> None:
        # Called from the handler of the parser's error, which says what was wrong ("bad Content-Length").
        exc = sys.exc_info()[1]
        why = str(exc) if isinstance(exc, h11.RemoteProtocolError) and str(exc) else msg.rstrip(".")
        body = json.dumps({"error": f"malformed HTTP request ({why})"}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                   (b"cache-control", b"no-store"), (b"connection", b"close")]
        try:
            self.transport.write(self.conn.send(h11.Response(status_code=400, headers=headers, reason=b"Bad Request")))
            self.transport.write(self.conn.send(h11.Data(data=body)))
            self.transport.write(self.conn.send(h11.EndOfMessage()))
        except h11.LocalProtocolError:  # too broken to answer in HTTP at all
            pass
        self.transport.close()


def build_app(session: Any, *, token: str | None = None, cors: str | None = None,
              web: WebSide | None = None) -> Starlette:
    """The kiosk's ASGI app: its routes on ``session``, guarded by ``token``, open to the ``cors`` origin.

    Parameters
    ----------
    session : KioskSession
    token : str or None
        Needed by ``/say``, ``/stop``, ``/status`` and ``/operator`` when given.
    cors : str or None
        The one origin whose pages may read the answers.
    web : WebSide or None
        The browser player's files and feed; without it only the API is served.

    Returns
    -------
    starlette.applications.Starlette
    """
    api = _Api(session, token=token, web=web)
    get, post = ["GET"], ["POST"]
    routes = [Route("/health", api.health, methods=get), Route("/status", api.status, methods=get),
              Route("/status/{uid:path}", api.utterance, methods=get), Route("/say", api.say, methods=post),
              Route("/stop", api.stop, methods=post), Route("/login", api.login_page, methods=get),
              Route("/login", api.login, methods=post)]
    if web is not None:
        routes += [Route(p, api.static, methods=get) for p in _STATIC]
        routes += [Route("/operator", api.operator, methods=get), Route("/face.json", api.face_json, methods=get),
                   Route("/ambient", api.ambient, methods=get),
                   Route("/ambient/{k}", api.ambient_chunk, methods=get),
                   Route("/utterances/{uid}/audio", api.audio, methods=get),
                   Route("/events", api.events, methods=get)]
    app = Starlette(routes=routes, middleware=[Middleware(_Edge, cors=cors)],
                    exception_handlers={404: api.not_found, 405: api.wrong_method, Exception: api.failed})
    app.router.redirect_slashes = False  # _Edge has made each path its one form already
    return app
