"""The viewer's gate: only its own pages may load it or drive it.

viser serves the page and its websocket from one `websockets` server and checks neither
``Host`` nor ``Origin``, so any web page could open a websocket to a viewer on the
user's localhost and move the arm, and a DNS-rebound name could read it. viser offers no
hook for this, so the gate sits in front of viser's own request handler: `guarding`
wraps the ``process_request`` that viser hands to `websockets.asyncio.server.serve`
while `viser.ViserServer` starts (and only then), so every HTTP request and every
websocket handshake is checked before viser sees it.

The rule (`Gate.refusal`): on a loopback address the ``Host`` must be a loopback name at
the bound port and so must an ``Origin``, where the browser sends one; on any other
address the ``Origin`` must match the ``Host`` and every request must carry the
session's random token — in the URL's query (``?token=…``, which sets a cookie) or that
cookie — as Jupyter does. A refused request gets 403 and changes nothing.
"""

import contextlib
import http
import http.cookies
import ipaddress
import secrets
import urllib.parse
from collections.abc import Callable, Iterator

_LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}
COOKIE = "jaxik-token"


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) names this machine only."""
    if host in _LOOPBACK_NAMES or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _split(netloc: str) -> tuple[str, int | None]:
    """A ``Host`` header (or an origin's netloc) as (name, port)."""
    parsed = urllib.parse.urlsplit("//" + netloc)
    try:
        port = parsed.port
    except ValueError:
        return netloc, -1
    return (parsed.hostname or ""), port


class Gate:
    """What the viewer accepts: see the module docstring. ``port`` is read per request
    (viser binds the next free port when the one asked for is taken)."""

    def __init__(self, host: str, port: Callable[[], int]):
        self.loopback = is_loopback(host)
        self.host = host
        self.port = port
        self.token = None if self.loopback else secrets.token_urlsafe(24)

    def _ours(self, name: str, port: int | None) -> bool:
        return port == self.port() and (is_loopback(name) or name == self.host)

    def refusal(self, headers, path: str) -> str | None:
        """Why a request is refused (None: accepted)."""
        host = headers.get("Host", "")
        name, port = _split(host)
        origin = headers.get("Origin")
        if self.loopback and not self._ours(name, port):
            return f"this viewer answers on localhost only, not as {host!r}"
        if origin is not None:
            o = urllib.parse.urlsplit(origin)
            try:
                o_port = o.port or {"http": 80, "https": 443}.get(o.scheme)
            except ValueError:
                o_port = -1
            ours = self._ours(o.hostname or "", o_port)
            same = (o.hostname, o_port) == (name, port)
            if not (ours if self.loopback else same):
                return f"a page from {origin!r} may not use this viewer"
        if self.token is not None and not self.carries_token(headers, path):
            return "this viewer needs its access token: open the URL it printed"
        return None

    def carries_token(self, headers, path: str) -> bool:
        if self.token is None:
            return True
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query)
        if secrets.compare_digest(query.get("token", [""])[0], self.token):
            return True
        jar = http.cookies.SimpleCookie()
        with contextlib.suppress(http.cookies.CookieError):
            jar.load(headers.get("Cookie", ""))
        morsel = jar.get(COOKIE)
        return morsel is not None and secrets.compare_digest(morsel.value, self.token)


@contextlib.contextmanager
def guarding(gate: Gate) -> Iterator[None]:
    """While the block runs, a websockets server started by viser checks each request
    with ``gate`` before viser's handler sees it, and a request that brought the token
    in its URL gets it back as a cookie (for the page's scripts and its websocket)."""
    import websockets.asyncio.server as ws

    real = ws.serve

    def serve(*args, process_request=None, process_response=None, **kwargs):
        def check(connection, request):
            why = gate.refusal(request.headers, request.path)
            if why is not None:
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"jaxik: {why}\n")
            return None if process_request is None else process_request(connection, request)

        def remember(connection, request, response):
            if gate.token is not None and "token=" in request.path:
                cookie = f"{COOKIE}={gate.token}; Path=/; HttpOnly; SameSite=Strict"
                response.headers["Set-Cookie"] = cookie
            if process_response is not None:
                return process_response(connection, request, response)
            return None

        return real(*args, process_request=check, process_response=remember, **kwargs)

    ws.serve = serve  # type: ignore[misc,assignment]
    try:
        yield
    finally:
        ws.serve = real  # type: ignore[misc]
