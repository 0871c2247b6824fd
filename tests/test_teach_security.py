"""The session's pages stay on this machine and with the people meant to use them (no browser).

Raw HTTP and WebSocket requests against a real front end: another site's Origin, another Host,
the experimenter's page without its token, a crafted client's share-tunnel request; and the
CLI with a busy port or a host that does not resolve: refused before anything is written.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest

from study.teach.security import REJECTED, FrameRejections

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    from study import runner as R
    from study.teach.app import Frontend

    root = tmp_path_factory.mktemp("sec")
    runner = R.Runner(None, "S7", root=root / "sessions", order=["K", "G", "KG"], preview="off")
    fe = Frontend(runner)
    fe.start()
    yield fe
    fe.close()
    runner.close()


def http_get(port: int, path: str = "/", host: str | None = None, extra: str = "") -> tuple[int, dict, bytes]:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host or f'127.0.0.1:{port}'}\r\n{extra}Connection: close\r\n\r\n"
                  .encode())
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {}
    for line in lines[1:]:
        k, _, v = line.partition(":")
        headers.setdefault(k.strip().lower(), []).append(v.strip())
    return int(lines[0].split()[1]), headers, body


def ws_upgrade(port: int, origin: str | None, host: str | None = None, path: str = "/", cookie: str = "") -> int:
    extra = ("Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
             "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: viser-v1.1.1\r\n")
    if origin:
        extra += f"Origin: {origin}\r\n"
    if cookie:
        extra += f"Cookie: {cookie}\r\n"
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host or f'127.0.0.1:{port}'}\r\n{extra}\r\n".encode())
        first = s.recv(4096).split(b"\r\n")[0].decode()
    return int(first.split()[1])


def test_served_on_loopback_only(live):
    for s in (live.server, live.exp_server):
        ws = s._websock_server  # noqa: SLF001
        assert ws._host == "127.0.0.1"  # noqa: SLF001 - never viser's 0.0.0.0 default


def test_other_hosts_and_origins_are_refused(live):
    port = live.server.get_port()
    code, _, body = http_get(port)
    assert code == 200 and b"<html" in body.lower()
    assert http_get(port, host="evil.example")[0] == 403
    assert http_get(port, host=f"evil.example:{port}")[0] == 403
    assert http_get(port, host=f"localhost:{port}")[0] == 200
    assert ws_upgrade(port, f"http://127.0.0.1:{port}") == 101
    assert ws_upgrade(port, "http://evil.example") == 403
    assert ws_upgrade(port, f"http://127.0.0.1:{port + 1}") == 403  # another local page, e.g. another port
    assert ws_upgrade(port, None, host="evil.example") == 403


def test_experimenter_page_needs_its_token(live):
    port = live.exp_server.get_port()
    assert http_get(port)[0] == 403
    assert http_get(port, f"/?token={live.token}x")[0] == 403
    code, headers, _ = http_get(port, f"/?token={live.token}")
    assert code == 200
    cookie = headers["set-cookie"][0].split(";")[0]
    assert ws_upgrade(port, f"http://127.0.0.1:{port}") == 403  # the page's WebSocket without the token
    assert ws_upgrade(port, f"http://127.0.0.1:{port}", cookie=cookie) == 101
    assert ws_upgrade(port, "http://evil.example", cookie=cookie) == 403
    # the participant's page does not open the experimenter's
    assert http_get(live.server.get_port(), f"/?token={live.token}")[0] == 200
    assert live.exp_server.get_port() != live.server.get_port()


def _send_share_request(port: int) -> None:
    import msgspec
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}/", subprotocols=["viser-v1.1.1"],
                 additional_headers={"Origin": f"http://127.0.0.1:{port}"}) as ws:
        ws.send(msgspec.msgpack.encode({"type": "ShareUrlRequest"}))
        time.sleep(1.0)


def test_a_crafted_share_request_opens_nothing(live, monkeypatch):
    import viser
    from viser import _viser

    opened = []
    monkeypatch.setattr(_viser, "ViserTunnel", lambda *a, **k: opened.append(a) or (_ for _ in ()).throw(
        RuntimeError("a tunnel was opened")))
    _send_share_request(live.server.get_port())
    assert opened == [] and live.server._share_tunnel is None  # noqa: SLF001

    # the same request does reach a plain viser server: the test's request is a real one
    plain = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    asked = []
    plain.request_share_url = lambda *a, **k: asked.append(1)
    try:
        _send_share_request(plain.get_port())
        assert asked == [1]
    finally:
        plain.stop()


def _study(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "HOME": str(tmp), "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "study.cli", "session", "--participant", "P05", "--root",
                           str(tmp / "sessions"), *args], capture_output=True, text=True, timeout=120, env=env)


def test_busy_port_or_bad_host_is_found_before_anything_is_written(tmp_path):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    try:
        r = _study(tmp_path, "--port", str(port))
    finally:
        busy.close()
    assert r.returncode == 2 and "already in use" in r.stderr and "Nothing was written" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "sessions" / "P05").exists()
    r = _study(tmp_path, "--host", "bogus.invalid")
    assert r.returncode == 2 and "bogus.invalid" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "sessions" / "P05").exists()
    r = _study(tmp_path, "--host", "192.0.2.1")  # TEST-NET: not an address of this machine
    assert r.returncode == 2 and "not one of this machine's" in r.stderr, r.stderr
    assert not (tmp_path / "sessions").exists() or not any((tmp_path / "sessions").iterdir())


# -- malformed WebSocket frames (issue 24 item 6): one line each, rate-limited, never a traceback --
def _nested(depth: int) -> bytes:
    return b"\x91" * depth + b"\x00"  # msgpack: a one-element array, `depth` deep


FRAMES = [b"\xc1\xc1\xc1", b"", _nested(100_000), msgspec.msgpack.encode({"type": "NoSuchMessage"}),
          msgspec.msgpack.encode({"type": "GuiUpdateFromClient", "uuid": "nope", "updates": {"value": 1}}),
          msgspec.msgpack.encode({"type": "ViewerCameraMessage"}), msgspec.msgpack.encode([1, 2, 3]),
          "a text frame"]


def _send(port: int, frame) -> None:
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}/", subprotocols=["viser-v1.1.1"], open_timeout=20,
                 additional_headers={"Origin": f"http://127.0.0.1:{port}"}) as ws:
        try:
            ws.send(frame)
            ws.recv(timeout=0.5)
        except Exception:  # the server closed this connection: the frame was refused
            pass


def test_malformed_frames_are_one_line_each_and_no_traceback(live, capfd):
    port = live.server.get_port()
    before = REJECTED.total
    for frame in FRAMES:
        _send(port, frame)
    time.sleep(1.0)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    refused = [line for line in err.splitlines() if line.startswith("refused:")]
    assert REJECTED.total - before >= 5  # garbage, empty, too deep, unknown type, text frame at least
    assert 1 <= len(refused) <= FrameRejections.LIMIT + 1
    assert any("malformed message from a page client" in line for line in refused)
    assert http_get(port)[0] == 200  # the page still serves a well-formed client


def test_the_rate_limit_says_how_many_were_not_shown():
    lines = []
    r = FrameRejections(lines.append)
    r.WINDOW_S = 0.2
    for i in range(50):
        r.note(f"frame {i}")
    assert lines == [f"refused: frame {i}" for i in range(r.LIMIT)]
    time.sleep(0.4)  # the window closes: the count is said without another frame
    assert lines[-1] == f"refused: {50 - r.LIMIT} more malformed page message(s) in the last 0.2 s (not shown one by one)"
    r.note("late")
    assert lines[-1] == "refused: late" and r.total == 51 and len(lines) == r.LIMIT + 2
