"""The participant's page with the physical world (issue 21): frames/s with objects moving, and a
preview's first animated frame after the click.

    python benchmarks/frontend_world.py [--task practice] [--previews 3]

Headless Debian chromium at 1280x800 (SwiftShader), a real runner and front end, one page:
- frames/s (requestAnimationFrame) while the hand is moved around with nothing held (the baseline,
  measured in the same page and run) and while it carries the cup (the cup's pose sent every frame):
  printed as the ratio carry / baseline (target >= 0.8: the objects' motion costs at most a fifth
  of the frame rate). The hand is moved as a gizmo drag moves it (each step's target to the page's
  hand guide, 30 a second), so both phases load the server alike.
- preview click -> the first animated frame (the arm's first pose sent), p50 (target <= 300 ms),
  and click -> the executed result, for the task's natural skill in the K-GUI editor.
There is no plain three.js page on these machines (no three.js outside viser's bundle), so the
baseline is this page without moving objects. The machine is 2 shared cores: quote medians and the
load average printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))


def measure(task_order=("KG", "G", "K"), previews: int = 3, seconds: float = 3.0) -> dict:
    from playwright.sync_api import sync_playwright

    from browser_util import FRAME_COUNTER, Live, button, launch, open_tab, natural_skill, wait_for
    from ckf.tasks import get_task
    from study import runner as R

    tmp = Path(tempfile.mkdtemp(prefix="bench-world-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "BW", root=tmp / "sessions", order=list(task_order))
    runner.handle(R.Next())  # practice, K-GUI
    live = Live(runner)
    fe = live.fe
    spec = get_task(runner.view()["task"])
    grasp = spec.natural_keyframes[0]
    res: dict = {"task": spec.name}
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = open_tab(ctx, live.url, "New demonstration", init=(FRAME_COUNTER,), settle_ms=1500)
            button(page, "New demonstration").click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 20, "the demonstration", page)
            guide = fe.controller_page().hand

            def hand_path(points, per_leg: float) -> float:
                """Move the hand through `points` (30 steps a second); returns frames/s meanwhile."""
                f0, t0 = page.evaluate("window.__frames"), time.perf_counter()
                for a, b in zip(points[:-1], points[1:]):
                    n = int(per_leg * 30)
                    for i in range(1, n + 1):
                        with guide._lock:
                            guide._target = (np.asarray(a) + (np.asarray(b) - a) * i / n, np.array(grasp.orientation))
                            guide._target_at = time.perf_counter()
                        guide._wake.set()
                        page.wait_for_timeout(33)
                fps = (page.evaluate("window.__frames") - f0) / (time.perf_counter() - t0)
                with guide._lock:
                    guide._released = True
                guide._wake.set()
                return fps

            def press(name: str) -> None:
                """Click a button by its name at its pixels (no Playwright waits: under load they time out)."""
                b = button(page, name)
                wait_for(lambda: b.count() > 0 and b.is_visible(), 60, f"the button {name!r}", page)
                b.scroll_into_view_if_needed()
                box = b.bounding_box()
                page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)

            g = np.asarray(grasp.position, float)
            high = g + [0.0, 0.0, 0.12]
            loop = [high, high + [0.06, 0.12, 0.0], high + [0.0, 0.2, 0.02], high + [0.06, 0.12, 0.0], high]
            fps_still, fps_carry, sent = [], [], []
            hand_path([np.asarray(fe.world.fk(fe.world.qpos)[0]), high], 1.0)
            for _ in range(2):
                fps_still.append(hand_path(loop, seconds / 4))  # nothing held: the cup stands still
            hand_path([high, g], 1.0)
            page.wait_for_timeout(500)
            press("Close hand")
            wait_for(lambda: runner.world.physics is not None and runner.world.physics.held, 20, "the grasp", page)
            hand_path([g, high], 1.0)
            u0 = fe.objects.view.updates_sent
            for _ in range(2):
                fps_carry.append(hand_path(loop, seconds / 4))  # carrying: the cup's pose every frame
            sent.append(fe.objects.view.updates_sent - u0)
            res["fps_still"], res["fps_carry"] = fps_still, fps_carry
            res["object_updates_while_carrying"] = sent[0]
            press("Open hand")
            page.wait_for_timeout(1500)
            press("End demonstration")
            page.wait_for_timeout(500)
            press("Edit the keyframes")
            press("Yes, edit the keyframes")  # (the page asks: the editor is one way)
            wait_for(lambda: runner.view()["editor_open"], 60, "the editor", page)
            natural_skill(fe.act, spec, len(runner.skill.keyframes))
            first, result = [], []
            for _ in range(previews):
                wait_for(lambda: not fe.animating and not runner.view()["preview_pending"], 120, "idle", page)
                n0 = len(fe.metrics["preview_motion"])
                got: list = []
                runner.subscribe(lambda n, got=got: got.append(time.perf_counter()) if n.kind == "preview_result"
                                 else None)
                button(page, "Preview").scroll_into_view_if_needed()
                box = button(page, "Preview").bounding_box()
                x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
                page.mouse.move(x, y)
                t = time.perf_counter()
                page.mouse.click(x, y)
                wait_for(lambda: len(fe.metrics["preview_motion"]) > n0, 60, "the first animated frame", page)
                first.append(fe.metrics["preview_motion"][n0] - t)
                wait_for(lambda: got, 120, "the executed result", page)
                result.append(got[0] - t)
            res["preview_click_to_first_frame_s"] = first
            res["preview_click_to_result_s"] = result
            ctx.close()
    finally:
        live.close()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--previews", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0, help="seconds of hand motion per frame-rate sample")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    r = measure(previews=args.previews, seconds=args.seconds)
    print(f"load average after: {os.getloadavg()}")
    still, carry = float(np.median(r["fps_still"])), float(np.median(r["fps_carry"]))
    first = float(np.median(r["preview_click_to_first_frame_s"]))
    print(f"frames/s, hand moving, nothing held   {still:5.1f}")
    print(f"frames/s, hand carrying the cup       {carry:5.1f}   ratio {carry / still:.2f} (target >= 0.8)")
    print(f"object pose messages while carrying   {r['object_updates_while_carrying']}")
    print(f"preview click -> first animated frame p50 {first * 1e3:.0f} ms (target <= 300 ms)")
    print(f"preview click -> executed result      p50 {np.median(r['preview_click_to_result_s']) * 1e3:.0f} ms")
    print(json.dumps(r))


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
