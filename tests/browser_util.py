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


def have_chromium() -> bool:
    return os.path.exists(CHROMIUM)
