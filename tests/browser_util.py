"""Shared by the real-browser tests and benchmarks/frontend.py: Debian's chromium via Playwright,
a session's front end on a live runner, and pixels of world points in a tab's view."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 800}
FRAME_COUNTER = "window.__frames = 0; (function f(){ window.__frames++; requestAnimationFrame(f); })();"


def wait_for(cond, timeout: float, what: str, page=None):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        if page is not None:
            page.wait_for_timeout(50)
        else:
            time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Live:
    """A runner served by the front end, stepped in a background thread."""

    def __init__(self, runner, **kw):
        from study.teach.app import Frontend

        self.runner = runner
        self.fe = Frontend(runner, **kw)
        self.url, self.experimenter_url = self.fe.start()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self.fe.run, kwargs={"stop": self._stop.is_set,
                                                                   "linger": lambda: True}, daemon=True)
        self.thread.start()

    def client(self):
        return self.fe.server.get_clients()[self.fe.controller]

    def close(self) -> None:
        self._stop.set()
        self.thread.join(10)
        self.fe.close()
        self.runner.close()


def launch(pw, user_data_dir: Path):
    """A fresh chromium profile (persistent context) at 1280x800, device scale 1."""
    return pw.chromium.launch_persistent_context(str(user_data_dir), executable_path=CHROMIUM, headless=True,
                                                 args=ARGS, viewport=VIEWPORT, device_scale_factor=1)


def open_tab(ctx, url: str, ready: str, *, init: tuple[str, ...] = (), settle_ms: int = 0, timeout_ms: int = 60000):
    """A new tab of `ctx` at `url` once it shows `ready` (a button's name, or a Playwright selector
    such as "text=Welcome"); the `init` scripts run before the page's own, `settle_ms` waited after."""
    page = ctx.new_page()
    for script in init:
        page.add_init_script(script)
    page.goto(url)
    if ready.startswith("text="):
        page.wait_for_selector(ready, timeout=timeout_ms)
    else:
        button(page, ready).wait_for(timeout=timeout_ms)
    if settle_ms:
        page.wait_for_timeout(settle_ms)
    return page


def edit_one_reachable_box(page, fe, runner) -> None:
    """K-GUI after a demonstration: open the editor (and confirm: it is one way), then leave one 8 cm
    box where the practice task plans (0.45, 0, 0.12), selected: what the benchmarks drag and preview."""
    from study import runner as R

    button(page, "Edit the keyframes").click()
    button(page, "Yes, edit the keyframes").click()
    wait_for(lambda: runner.view()["editor_open"], 30, "the editor", page)
    fe.act(R.GuiCreate(center=[0.45, 0.0, 0.12], half_extents=[0.04] * 3))
    for _ in range(len(runner.skill.keyframes) - 1):
        fe.act(R.GuiDelete(index=0))
    fe.act(R.GuiSelect(0))
    page.wait_for_timeout(1500)


def project(camera, point, w: float = 1280.0, h: float = 800.0) -> tuple[float, float]:
    """Pixel of a world point in a tab whose camera is `camera` (viser: OpenCV frame, +z forward,
    +y down; `fov` is the vertical field of view)."""
    from study.teach import geometry

    r = geometry.matrix(camera.wxyz)
    p = r.T @ (np.asarray(point, float) - np.asarray(camera.position, float))
    f = (h / 2) / np.tan(camera.fov / 2)
    return float(w / 2 + f * p[0] / p[2]), float(h / 2 + f * p[1] / p[2])


def drag(page, start, end, steps: int = 12, pause_ms: int = 40) -> None:
    page.mouse.move(*start)
    page.wait_for_timeout(150)
    page.mouse.down()
    for i in range(1, steps + 1):
        a = i / steps
        page.mouse.move(start[0] + a * (end[0] - start[0]), start[1] + a * (end[1] - start[1]))
        page.wait_for_timeout(pause_ms)
    page.wait_for_timeout(150)
    page.mouse.up()


def button(page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def failure_screenshot(page, folder: Path) -> None:
    """After a failure: the tab as it was, in `folder` (its path printed)."""
    if page is not None and not page.is_closed():
        page.screenshot(path=str(folder / "failure.png"))
        print("failure screenshot:", folder / "failure.png")


def have_chromium() -> bool:
    return os.path.exists(CHROMIUM)


def natural_skill(act, spec, existing: int, hands: bool = True) -> None:
    """Replace the editor's skill (`existing` c-keyframes) by the task's natural keyframes as 1 cm
    boxes, sent through `act` (a front end's `act` or a runner's `handle`); `hands=False` leaves
    every hand open (the caller sets the ones it wants)."""
    from study import runner as R

    for _ in range(existing):
        act(R.GuiDelete(index=0))
    for k in spec.natural_keyframes:
        act(R.GuiCreate(center=list(k.position), half_extents=[0.01] * 3))
        act(R.GuiRotate(orientation=list(k.orientation)))
        if hands and k.hand == "closed":
            act(R.HandToggled(hand="closed"))


class MessageCounter:
    """Every message the server sends a tab, decoded from its WebSocket frames (viser's wire
    format: two little-endian lengths, zstd-compressed msgpack {"messages": [...]}, raw buffers).
    Playwright delivers frames only while the test is inside a Playwright call: wait with
    `page.wait_for_timeout`, not `time.sleep`."""

    def __init__(self, page):
        self.messages: list[tuple[float, str, str]] = []  # (monotonic s, type, a short summary)
        page.on("websocket", self._on_socket)

    def _on_socket(self, ws) -> None:
        ws.on("framereceived", self._on_frame)

    def _on_frame(self, payload) -> None:
        import msgspec
        import zstandard

        if isinstance(payload, str):
            return
        n = int.from_bytes(payload[0:8], "little")
        c = int.from_bytes(payload[8:16], "little")
        inner = zstandard.ZstdDecompressor().decompress(payload[16:16 + c], max_output_size=n)
        t = time.monotonic()
        for m in msgspec.msgpack.decode(inner).get("messages") or []:
            what = m.get("updates") or m.get("name") or m.get("uuid") or ""
            self.messages.append((t, str(m.get("type")), str(what)[:80]))

    def over(self, page, seconds: float) -> list[tuple[float, str, str]]:
        """The messages received while the page idles for `seconds`."""
        page.wait_for_timeout(300)  # frames of what came before
        t0 = time.monotonic()
        page.wait_for_timeout(seconds * 1000)
        return [m for m in self.messages if m[0] >= t0]


#: in the page: each shown button's label and whether a click at its centre reaches it: inside the
#: window, not clipped by a scrolled panel or list, and (if enabled) not covered by anything
REACHABLE_BUTTONS = """() => {
  function clipped(el, x, y) {
    for (let a = el.parentElement; a; a = a.parentElement) {
      const s = getComputedStyle(a);
      if (/(hidden|auto|scroll|clip)/.test(s.overflowX + s.overflowY)) {
        const q = a.getBoundingClientRect();
        if (y < q.top || y > q.bottom || x < q.left || x > q.right) return true;
      }
    }
    return false;
  }
  return Array.from(document.querySelectorAll('button')).filter(b => {
    const r = b.getBoundingClientRect(); const s = getComputedStyle(b);
    return r.width > 0 && r.height > 0 && s.visibility !== 'hidden' && !b.hidden; }).map(b => {
    const r = b.getBoundingClientRect(); const x = r.left + r.width / 2, y = r.top + r.height / 2;
    const inside = x >= 0 && y >= 0 && x < window.innerWidth && y < window.innerHeight;
    const hit = inside ? document.elementFromPoint(x, y) : null;
    const reachable = inside && !clipped(b, x, y) && (b.disabled || (!!hit && b.contains(hit)));
    return {label: b.innerText.trim(), top: Math.round(r.top), bottom: Math.round(r.bottom), reachable: reachable,
            disabled: b.disabled}; });
}"""


class Burners:
    """n CPU-bound processes beside a benchmark (the 'loaded machine' of issue 22's budgets), as a
    context manager: started on entry, killed and waited for on exit."""

    def __init__(self, n: int):
        self.n = int(n)
        self.procs: list = []

    def __enter__(self) -> "Burners":
        import subprocess
        import sys

        self.procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(self.n)]
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
            p.wait()
