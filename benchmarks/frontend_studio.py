"""The retired MuJoCo Studio front end, measured the way `benchmarks/frontend.py` measures viser's.

Studio's plugins were removed from the tree (issue 10); this script measures them from an
exported copy of the last tree that had them:

    git archive 2cf409c | tar -x -C /tmp/studio-tree
    PYTHONPATH=/tmp/studio-tree python benchmarks/frontend_studio.py     # prints one JSON line

`benchmarks/frontend.py --studio-tree /tmp/studio-tree` runs this in a subprocess in the same
run as the viser measurement and prints both side by side. Same browser, viewport (1280x800,
device scale 1), same runner and same clicks: a K-GUI practice (drag the hand, Record keyframe
clicks, then the editor's Preview).
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
FRAME_COUNTER = "window.__frames = 0; (function f(){ window.__frames++; requestAnimationFrame(f); })();"


def pct(xs, q):
    xs = sorted(xs)
    if not xs:
        return None
    return float(np.percentile(xs, q))


def log_times(runner):
    """Record when each log record was written (perf_counter), by channel and event."""
    out: list[tuple[float, str, str]] = []
    orig = runner._log

    def _log(record):
        r = orig(record)
        out.append((time.perf_counter(), record.channel, str(r.get("event"))))
        return r

    runner._log = _log
    return out


def main() -> dict:
    from playwright.sync_api import sync_playwright

    from study import runner as R
    from study.teach import app, scene, ui
    from study.teach.bridge import TeachContext
    from study.teach.gui_editor import GuiEditorPanel
    from study.teach.runner_session import RunnerSession
    from mujoco.studio import ux

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    tmp = Path(tempfile.mkdtemp(prefix="bench-studio-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "B1", root=tmp / "sessions", order=["KG", "G", "K"])
    runner.handle(R.Next())  # introduction -> practice (K-GUI)
    times = log_times(runner)
    session = RunnerSession(runner)
    ctx = TeachContext(session)
    stop = threading.Event()
    res: dict = {"front_end": "studio"}
    with app.settings_ini(tmp / "studio.ini"):
        handle = app.launch(ctx, port=0)
        port = app.viewer_port(handle)
        loop = threading.Thread(target=lambda: [handle.sync() for _ in iter(lambda: stop.is_set(), True)],
                                daemon=True)
        loop.start()
        viewer = next(p for p in handle.teach_plugins if isinstance(p, GuiEditorPanel)).viewer
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800}, device_scale_factor=1)
                page.add_init_script(FRAME_COUNTER)
                t0 = time.perf_counter()
                with page.expect_console_message(lambda m: "First remote draw frame applied" in m.text,
                                                 timeout=60000):
                    page.goto(f"http://127.0.0.1:{port}/")
                res["load_to_first_frame_s"] = time.perf_counter() - t0
                page.mouse.move(640, 400)
                page.wait_for_timeout(3000)

                def rect(wid):
                    t_end = time.monotonic() + 30
                    while time.monotonic() < t_end:
                        if ui.RECTS.get(wid):
                            x0, y0, x1, y1 = ui.RECTS[wid]
                            return (x0 + x1) / 2, (y0 + y1) / 2
                        page.wait_for_timeout(100)
                    raise TimeoutError(wid)

                def click_to_log(wid, channel, event, timeout=20.0):
                    n0 = sum(1 for _, c, e in times if c == channel and e == event)
                    x, y = rect(wid)
                    page.mouse.move(x, y)
                    t = time.perf_counter()
                    page.mouse.click(x, y)
                    t_end = time.monotonic() + timeout
                    while time.monotonic() < t_end:
                        hits = [tt for tt, c, e in times if c == channel and e == event]
                        if len(hits) > n0:
                            return hits[n0] - t
                        page.wait_for_timeout(10)
                    return None

                lat = [click_to_log("new_demo", "/teach/kinesthetic", "demonstration_started")]
                # frames/s and drag-to-arm during a drag of the hand (Ctrl + right drag, as its users had to)
                tm = ctx.tm
                wrist = tm.model.body(scene.WRIST_BODY).id
                from test_browser_e2e import find_pixel
                x, y = find_pixel(viewer, tm.handle_body, ux, w=1280.0, h=768.0)
                for _ in range(8):
                    page.mouse.move(x, y)
                    page.mouse.click(x, y)
                    page.wait_for_timeout(120)
                    page.mouse.click(x, y)
                    page.wait_for_timeout(400)
                    if int(viewer.perturb.select) == tm.handle_body:
                        break
                res["handle_selected"] = int(viewer.perturb.select) == tm.handle_body
                start = handle.data.xpos[wrist].copy()
                page.keyboard.down("Control")
                page.mouse.down(button="right")
                f0 = page.evaluate("window.__frames")
                td = time.perf_counter()
                moved_at = None
                for i in range(1, 21):
                    page.mouse.move(x, y - 6 * i)
                    page.wait_for_timeout(150)
                    if moved_at is None and np.linalg.norm(handle.data.xpos[wrist] - start) > 1e-3:
                        moved_at = time.perf_counter()
                dt = time.perf_counter() - td
                res["fps_during_drag"] = (page.evaluate("window.__frames") - f0) / dt
                page.mouse.up(button="right")
                page.keyboard.up("Control")
                res["drag_to_arm_s"] = (moved_at - td) if moved_at else None
                res["arm_moved_m"] = float(np.linalg.norm(handle.data.xpos[wrist] - start))
                for _ in range(8):
                    lat.append(click_to_log("record_keyframe", "/teach/kinesthetic", "keyframe_recorded"))
                res["button_to_log_s"] = [v for v in lat if v is not None]
                res["button_clicks_lost"] = sum(v is None for v in lat)
                click_to_log("open_in_editor", "/skill", "None")
                click_to_log("gui_create", "/teach/gui", "created")
                prev = []
                for _ in range(3):
                    x, y = rect("preview")
                    page.mouse.move(x, y)
                    t = time.perf_counter()
                    page.mouse.click(x, y)
                    t_end = time.monotonic() + 60
                    got = None
                    while time.monotonic() < t_end:
                        if ctx.playback is not None:
                            got = time.perf_counter() - t
                            break
                        page.wait_for_timeout(10)
                    prev.append(got)
                    page.wait_for_timeout(4000)
                res["preview_click_to_motion_s"] = [v for v in prev if v is not None]
                browser.close()
        finally:
            stop.set()
            loop.join(10)
            handle.close()
            session.close()
    return res


if __name__ == "__main__":
    r = main()
    for k in ("button_to_log_s", "preview_click_to_motion_s"):
        v = r.get(k) or []
        r[k + "_p50"], r[k + "_p90"] = pct(v, 50), pct(v, 90)
    print(json.dumps(r))
    sys.stdout.flush()
    os._exit(0)
