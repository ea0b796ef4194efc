"""The kiosk's HTTP API, served by uvicorn (an ASGI server) on a thread of its own, loopback by default.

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
method, 411 no Content-Length, 413 body or text too large, 429 queue full, 503 shutting down, 500 a
fault of the kiosk's own (also one line on stderr).

The server binds to loopback unless ``allow_remote`` is given, and then only
with a token: exposing the kiosk is a decision to make on purpose.  A request
the HTTP parser refuses (a bad ``Content-Length``, a malformed request line)
gets a 400 in the same JSON shape.

The app (routes, auth, limits, CORS, the event stream) is
``facemap.live.kiosk_app``; the address, token and rate checks are
``facemap.live.kiosk_guard``.  This module binds the socket, runs uvicorn on
it and stops it cleanly: ``close()`` ends the event streams, tells uvicorn
to exit (``should_exit``) and waits for its thread.  Without the ``web`` extra
(Starlette, uvicorn) this module still imports and its checks still work;
``make_server`` is then a one-line ``MissingExtra`` error naming it.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import sys
import threading
from typing import TYPE_CHECKING

from ..extras import require
from .kiosk_guard import (
    MAX_BODY,
    MIN_TOKEN,
    TOKEN_COOKIE,
    BindError,
    check_bind,
    check_origin,
    check_token,
    is_loopback,
)

if TYPE_CHECKING:
    from .kiosk import KioskSession

__all__ = ["KioskServer", "BindError", "make_server", "check_bind", "check_token", "check_origin", "is_loopback",
           "MAX_BODY", "TOKEN_COOKIE", "MIN_TOKEN"]

# A client that opens a connection and sends nothing must not hold it forever, seconds.
_IDLE_S = 10
# How long close() lets the open answers finish before it cuts them, seconds.
_GRACE_S = 2


class KioskServer:
    """An HTTP server (uvicorn, on a thread of its own) for one ``KioskSession``.

    Parameters
    ----------
    session : KioskSession
    host, port : str, int
        Where to listen; ``port=0`` picks a free port.
    verbose : bool
        Log each request to stderr.
    token, cors, web
        As ``make_server`` takes them.

    Attributes
    ----------
    session : KioskSession
    url : str
        ``http://host:port`` it listens on.
    server_address : tuple
        The bound socket's address, ``(host, port)`` (IPv6: four items).
    """

    def __init__(self, session: KioskSession, host: str = "127.0.0.1", port: int = 8765, *, verbose: bool = False,
                 token: str | None = None, cors: str | None = None, web: bool = True):
        self.session = session
        self.verbose = verbose
        check_token("127.0.0.1", token)  # a given token must be a usable one, wherever it is served
        check_origin(cors)
        self.token = token
        self.cors = cors
        # the server's parts are the 'web' extra: without it the address checks above still work
        uvicorn = require("uvicorn")
        require("starlette")
        from . import kiosk_app

        self._log = kiosk_app.LOG
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.listen(128)
        except OSError as e:
            sock.close()
            raise BindError(f"cannot listen on {host}:{port} ({e.strerror or e})") from None
        self._sock = sock
        self.server_address = sock.getsockname()
        h, p = self.server_address[:2]
        self.url = f"http://[{h}]:{p}" if ":" in h else f"http://{h}:{p}"
        self.web = kiosk_app.WebSide(session) if web else None
        self.app = kiosk_app.build_app(session, token=token, cors=cors, web=self.web)
        config = uvicorn.Config(self.app, http=kiosk_app.KioskProtocol, ws="none", lifespan="off", loop="asyncio",
                                interface="asgi3", log_config=None, access_log=verbose, server_header=False,
                                headers=[("server", "facemap-kiosk/1")], timeout_keep_alive=_IDLE_S,
                                timeout_graceful_shutdown=_GRACE_S)
        self._server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None
        self._log_handler: logging.Handler | None = None

    def start(self) -> "KioskServer":
        """Serve on a background thread (the socket already listens: requests sent now wait for it)."""
        if self._thread is not None:
            return self
        if self.verbose:
            self._log_handler = logging.StreamHandler(sys.stderr)
            self._log.addHandler(self._log_handler)
        self._thread = threading.Thread(target=self._serve, name="kiosk-http", daemon=True)
        self._thread.start()
        return self

    def _serve(self) -> None:
        asyncio.run(self._server.serve(sockets=[self._sock]))

    def close(self) -> None:
        """Stop serving and close the socket (idempotent)."""
        if self.web is not None:
            self.web.close()  # ends the /events streams, so their answers finish
        if self._thread is not None:
            self._server.should_exit = True
            self._thread.join(timeout=_GRACE_S + 3.0)
            if self._thread.is_alive():
                self._server.force_exit = True
                self._thread.join(timeout=2.0)
            self._thread = None
        if self._log_handler is not None:
            self._log.removeHandler(self._log_handler)
            self._log_handler = None
        self._sock.close()

    def __enter__(self) -> "KioskServer":
        return self

    def __exit__(self, *exc: object) -> None:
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
