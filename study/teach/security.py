"""What keeps the session's pages to this machine and to the people meant to use them.

viser, measured here, listens on 0.0.0.0 by default, answers any Host header and upgrades a
WebSocket whatever its Origin (so any web page the experimenter's browser opens could drive the
session: cross-site WebSocket hijacking, DNS rebinding), and lets any client ask for a public
share tunnel. This module:

- `check_serveable(host, port)`: binds the address once BEFORE the session writes anything, so a
  busy port or an unknown host is a clear `ServeError`, not a traceback after `session.mcap`
  was created (issue 15, item 10);
- `guarded_serve()`: a context in which viser's websockets server gets a request filter that
  answers 403 to HTTP and WebSocket requests whose Host or Origin is not the served address (and,
  for the experimenter's page, whose URL lacks the page's token);
- `refuse_share(server)`: takes the share-tunnel handlers off a ViserServer and replaces
  `request_share_url` with a refusal, so a crafted client's ShareUrlRequest opens nothing;
- a malformed WebSocket frame (not msgpack, nested too deep, a text frame, a message a handler
  chokes on) is one line on stderr, at most `FrameRejections.LIMIT` a `WINDOW_S`, never a
  traceback (viser lets the exception out of its connection handler, websockets and asyncio then
  print it with its traceback: a crafted client could flood the experimenter's terminal). The
  frame's connection is closed, as viser closes it; the session goes on.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import http
import ipaddress
import socket
import sys
import threading
import time
import weakref
from typing import Callable, Iterator
from urllib.parse import parse_qs, urlsplit

from study.errors import StudyError

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")


class ServeError(StudyError, RuntimeError):
    """The session's page cannot be served at the requested address (nothing was written)."""


def is_loopback(host: str) -> bool:
    """Whether `host` names this machine only: 'localhost' or a loopback IP address (127.x, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_serveable(host: str, port: int, *, what: str = "the participant page") -> int:
    """Bind (host, port) once and release it; returns the port (the OS's choice for port 0).

    Raises ServeError naming the address and the fix when the host does not resolve or is not an
    address of this machine, or the port is taken or not allowed.
    """
    if not 0 <= int(port) <= 65535:
        raise ServeError(f"--port {port}: a port is a number from 1 to 65535 (0 picks a free one)")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise ServeError(f"--host {host}: cannot serve {what} there: the name does not resolve ({e}). "
                         "Use 127.0.0.1 (the default) or an address of this machine.") from None
    family, _, _, _, addr = infos[0]
    s = socket.socket(family, socket.SOCK_STREAM)
    try:
        s.bind(addr)
        return int(s.getsockname()[1])
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise ServeError(f"--port {port}: the port is already in use on {host} (another session or "
                             f"program listens there). Choose another port, e.g. --port {port + 1}, or "
                             "leave --port out to take a free one.") from None
        if e.errno == errno.EADDRNOTAVAIL:
            raise ServeError(f"--host {host}: that address is not one of this machine's, so {what} cannot "
                             "listen there. Use 127.0.0.1 (the default) or an address of this machine.") from None
        if e.errno == errno.EACCES:
            raise ServeError(f"--port {port}: this user may not listen on ports below 1024. Use a port "
                             "from 1024 up, or leave --port out.") from None
        raise ServeError(f"cannot listen on {host}:{port} for {what}: {e}") from None
    finally:
        s.close()


def free_port(host: str, start: int = 8080, tries: int = 50) -> int:
    """The first port from `start` that `check_serveable` accepts (else one the OS picks)."""
    for p in range(start, start + tries):
        try:
            return check_serveable(host, p)
        except ServeError as e:
            if "already in use" not in str(e):
                raise
    return check_serveable(host, 0)


# -- the request filter ----------------------------------------------------------------------------
def _host_names(host: str) -> set[str]:
    names = {host.lower()}
    if is_loopback(host):
        names |= {"127.0.0.1", "localhost", "[::1]"}
    if ":" in host and not host.startswith("["):
        names.add(f"[{host.lower()}]")
    return names


def request_refusal(headers, path: str, served_host: str, port: int, token: str | None) -> str | None:
    """Why a request must be refused (None: it may pass). `headers`: a mapping with .get()."""
    names = _host_names(served_host)
    allowed = {f"{n}:{port}" for n in names}
    host_hdr = (headers.get("Host") or "").strip().lower()
    if host_hdr not in allowed:
        return f"Host {host_hdr!r} is not this session's address"
    origin = headers.get("Origin")
    if origin is not None:
        o = urlsplit(origin.strip().lower())
        if o.scheme != "http" or o.netloc not in allowed:
            return f"Origin {origin!r} is not this session's page"
    if token is not None and not (_same(query_token(path), token) or _same(cookie_token(headers, port), token)):
        return "this page needs the token printed in the experimenter's terminal (…/?token=...)"
    return None


def query_token(path: str) -> str:
    """The `token` query parameter of a request path ("" without one)."""
    return (parse_qs(urlsplit(path).query).get("token") or [""])[0]


def cookie_name(port: int) -> str:
    """The name of the cookie that keeps the experimenter's token for the page on `port`."""
    return f"ckf_experimenter_{int(port)}"


def cookie_token(headers, port: int) -> str:
    """The token a browser keeps for this port after opening the page with it (the page's own
    WebSocket carries no query string, but the browser sends the cookie with it)."""
    from http.cookies import CookieError, SimpleCookie

    c = SimpleCookie()
    try:
        c.load(headers.get("Cookie") or "")
    except CookieError:
        return ""
    m = c.get(cookie_name(port))
    return m.value if m is not None else ""


def _same(a: str, b: str) -> bool:
    import hmac
    return hmac.compare_digest(a.encode(), b.encode())


class _Rules:
    """Per (bound) port: served host and token, read by the filter on each request."""

    def __init__(self) -> None:
        self.by_port: dict[int, tuple[str, str | None]] = {}
        self.pending: tuple[str, str | None] | None = None


_RULES = _Rules()
_PATCH_LOCK = threading.Lock()


def _filter(inner: Callable | None):
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    def process_request(connection, request):
        port = int(connection.local_address[1])
        rule = _RULES.by_port.get(port) or _RULES.pending
        if rule is None:
            why = "the session is not serving on this port"
        else:
            why = request_refusal(request.headers, request.path, rule[0], port, rule[1])
        if why is not None:
            body = f"Refused: {why}.\n".encode()
            return Response(http.HTTPStatus.FORBIDDEN, "Forbidden",
                            Headers({"Content-Type": "text/plain; charset=utf-8",
                                     "Content-Length": str(len(body))}), body)
        response = inner(connection, request) if inner is not None else None
        if response is not None and request.path.partition("?")[0] in ("/", "/index.html"):
            response = _with_page_style(response, _PAGE_HEAD.get(port, b""))
        if rule is not None and rule[1] is not None and response is not None and query_token(request.path):
            response.headers["Set-Cookie"] = (f"{cookie_name(port)}={rule[1]}; Path=/; HttpOnly; "
                                              "SameSite=Strict")
        return response

    return process_request


@contextlib.contextmanager
def guarded_serve(host: str, token: str | None = None) -> Iterator[Callable[[int], None]]:
    """Construct ViserServers inside this context: their websockets server gets the filter.

    Yields `bind(port)`, to be called with the server's bound port once it is known.
    """
    import websockets.asyncio.server as ws_server

    with _PATCH_LOCK:
        orig = ws_server.serve

        def serve(handler, *args, **kwargs):
            kwargs["process_request"] = _filter(kwargs.get("process_request"))
            _guard_loop(asyncio.get_running_loop())
            return orig(_guarded_handler(handler), *args, **kwargs)

        ws_server.serve = serve
        _RULES.pending = (host, token)
        try:
            yield lambda port: _RULES.by_port.__setitem__(int(port), (host, token))
        finally:
            ws_server.serve = orig
            _RULES.pending = None


class FrameRejections:
    """One line per rejected frame on stderr, at most LIMIT lines in WINDOW_S seconds; the lines
    not shown are counted and said in one line when their window closes."""

    LIMIT = 5
    WINDOW_S = 10.0

    def __init__(self, write: Callable[[str], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._write = write or (lambda line: print(line, file=sys.stderr, flush=True))
        self._window = -1e18
        self._shown = 0
        self._hidden = 0
        self.total = 0

    def note(self, why: str) -> None:
        """Count one rejected frame (`why`): write its line, unless LIMIT lines were written in this window."""
        lines = []
        with self._lock:
            self.total += 1
            now = time.monotonic()
            if now - self._window >= self.WINDOW_S:
                if self._hidden:
                    lines.append(f"refused: {self._hidden} more malformed page message(s) in the last "
                                 f"{self.WINDOW_S:g} s (not shown one by one)")
                self._window, self._shown, self._hidden = now, 0, 0
            if self._shown < self.LIMIT:
                self._shown += 1
                lines.append(f"refused: {why}")
            else:
                self._hidden += 1
                if self._hidden == 1:  # say the count when this window closes, even if no frame follows
                    t = threading.Timer(max(0.0, self._window + self.WINDOW_S - now), self._close_window)
                    t.daemon = True
                    t.start()
        for line in lines:
            self._write(line)

    def _close_window(self) -> None:
        with self._lock:
            hidden, self._hidden = self._hidden, 0
        if hidden:
            self._write(f"refused: {hidden} more malformed page message(s) in the last {self.WINDOW_S:g} s "
                        "(not shown one by one)")


#: the rejected frames of every page served in this process
REJECTED = FrameRejections()


def _what(e: BaseException) -> str:
    """'KeyError: 'x' (at module.py:12)': the error in one line, and where it was raised."""
    text = str(e).replace("\n", " ")[:120]
    tb, where = e.__traceback__, ""
    while tb is not None:
        where = f"{tb.tb_frame.f_code.co_filename.rsplit('/', 1)[-1]}:{tb.tb_lineno}"
        tb = tb.tb_next
    return f"{type(e).__name__}{': ' + text if text else ''}" + (f" (at {where})" if where else "")


def _guarded_handler(handler: Callable) -> Callable:
    """viser's connection handler, with an exception out of it (a frame it could not decode) logged
    as one rate-limited line instead of websockets' traceback."""

    async def guarded(connection, *args):
        try:
            return await handler(connection, *args)
        except Exception as e:  # anything a client's bytes can make viser's consumer raise
            peer = getattr(connection, "remote_address", None)
            REJECTED.note(f"a malformed message from a page client{f' at {peer[0]}:{peer[1]}' if peer else ''} "
                          f"({_what(e)}); its connection was closed")

    return guarded


def _guard_loop(loop: asyncio.AbstractEventLoop) -> None:
    """A message handler that fails in viser's loop (a client's message naming nothing, say) is one
    rate-limited line, not asyncio's "Task exception was never retrieved" traceback."""
    if loop in _GUARDED_LOOPS:
        return

    def on_error(loop, context):
        e = context.get("exception")
        if isinstance(e, Exception):
            REJECTED.note(f"a page message could not be handled ({_what(e)})")
            return
        loop.default_exception_handler(context)

    loop.set_exception_handler(on_error)
    _GUARDED_LOOPS.add(loop)


_GUARDED_LOOPS: "weakref.WeakSet[asyncio.AbstractEventLoop]" = weakref.WeakSet()


def forget_port(port: int) -> None:
    """Drop the served port's rules and page head (its server was stopped)."""
    _RULES.by_port.pop(int(port), None)
    _PAGE_HEAD.pop(int(port), None)


#: per port: more of the page's <head> (`set_page_head`)
_PAGE_HEAD: dict[int, bytes] = {}


def set_page_head(port: int, html: str) -> None:
    """Add `html` to the <head> of the page served on `port` (after PAGE_STYLE)."""
    _PAGE_HEAD[int(port)] = html.encode()


#: viser's own panel button (connection address, scene tree with hide toggles, dev settings):
#: nothing a participant needs, and the scene tree lets them hide the robot by accident
PAGE_STYLE = b"<style>button:has(svg.tabler-icon-adjustments){display:none !important}</style>"


def _with_page_style(response, head: bytes = b""):
    """index.html with PAGE_STYLE (and `head`) in its head (gzip kept if the client asked for it)."""
    import gzip

    from websockets.datastructures import Headers
    from websockets.http11 import Response

    if response.status_code != 200 or not (response.headers.get("Content-Type") or "").startswith("text/html"):
        return response
    zipped = response.headers.get("Content-Encoding") == "gzip"
    body = gzip.decompress(response.body) if zipped else bytes(response.body)
    if b"</head>" not in body:
        return response
    body = body.replace(b"</head>", PAGE_STYLE + head + b"</head>", 1)
    if zipped:
        body = gzip.compress(body)
    headers = Headers(response.headers)
    del headers["Content-Length"]
    headers["Content-Length"] = str(len(body))
    return Response(response.status_code, response.reason_phrase, headers, body)


# -- share tunnels ---------------------------------------------------------------------------------
def refuse_share(server) -> None:
    """No public share tunnel, whatever a client sends."""
    from viser import _messages

    ws = server._websock_server  # noqa: SLF001 - viser has no public switch for this
    handlers = getattr(ws, "_incoming_handlers", None)
    if isinstance(handlers, dict):
        for msg_type in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
            handlers.pop(msg_type, None)

    def request_share_url(*_a, **_k):
        print("refused: a client asked for a public share link of the session; none was opened")
        return None

    server.request_share_url = request_share_url
