"""What the kiosk's HTTP server checks before it serves: where it binds, its token, its limits.

Pure functions and one small thread-safe counter, no web framework: the
server (``facemap.live.kiosk_http``) and its app (``facemap.live.kiosk_app``)
share them, and the CLI calls the address checks before any slow work.
"""

from __future__ import annotations

import collections
import hmac
import ipaddress
import re
import socket
import threading
import time
import urllib.parse
from collections.abc import Mapping

from ..errors import FacemapError

__all__ = ["BindError", "is_loopback", "check_bind", "check_token", "check_origin", "token_given", "authorized",
           "PerClient", "MAX_BODY", "TOKEN_COOKIE", "MIN_TOKEN"]

#: Largest request body read, bytes (the text limit is the session's).
MAX_BODY = 64 * 1024
#: The login cookie's name.
TOKEN_COOKIE = "facemap_token"
#: Shortest token accepted, characters.
MIN_TOKEN = 12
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
    addrs = {str(info[4][0]) for info in infos}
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


def token_given(headers: Mapping[str, str]) -> str | None:
    """The token a request carries: ``Authorization: Bearer TOKEN``, else the login cookie, else None.

    Parameters
    ----------
    headers : Mapping[str, str]
        The request's headers, looked up by lower-case name.
    """
    auth = headers.get("authorization", "")
    if auth[:7].lower() == "bearer ":
        return auth[7:].strip()
    for part in headers.get("cookie", "").split(";"):
        k, _, v = part.strip().partition("=")
        if k == TOKEN_COOKIE:
            return urllib.parse.unquote(v)
    return None


def authorized(token: str | None, headers: Mapping[str, str]) -> bool:
    """Whether a request with ``headers`` may use what ``token`` protects (always, without a token)."""
    if token is None:
        return True
    given = token_given(headers)
    return given is not None and same_token(given, token)


def same_token(given: str, token: str) -> bool:
    """``given == token`` in time that does not depend on where they differ."""
    return hmac.compare_digest(given.encode("utf-8", "replace"), token.encode("utf-8"))


class PerClient:
    """At most ``per_minute`` events per client address in any minute (thread-safe, bounded memory).

    Parameters
    ----------
    per_minute : int
        Events allowed per address in any 60 s.
    """

    def __init__(self, per_minute: int) -> None:
        if isinstance(per_minute, bool) or not isinstance(per_minute, int) or per_minute < 1:
            raise ValueError(f"PerClient.per_minute must be a positive integer, got {per_minute!r}")
        self.per_minute = per_minute
        self._seen: dict[str, collections.deque[float]] = {}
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
