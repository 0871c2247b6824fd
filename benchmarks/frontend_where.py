"""Where the time of "button -> page text" goes (issue 22's budget of 100 ms), part by part.

    python benchmarks/frontend_where.py [--burners 0,4] [--render-scales 0.05,0.5,1] [--clicks 9]

Headless Debian chromium at 1280x800 (SwiftShader), a real runner and front end, practice K: each
"Record keyframe" click is timed on one wall clock in four parts:
  click -> callback      the page's click (page clock) to the server's callback (viser's thread);
  callback -> handled    the front-end lock and the runner's handling of the event;
  handled -> update      until the page loop redraws the status text (`ParticipantPage._kin`);
  update -> DOM          until a MutationObserver in the page sees the new text (viser's send
                         window, the websocket, React's render: the browser's main thread).
and "reload -> controls" (budget 2 s) in three: reload -> the load event (HTML and viser's bundle),
-> the server's connect callback (viser calls it after the page's first camera message, i.e. once
its JavaScript booted, the scene backlog arrived and the canvas drew), -> the first control seen.
Each for each number of CPU-bound processes beside it (`--burners`) and each 3D render scale
(`?fixedDpr=`, the share of the screen's pixels the software WebGL draws each frame). The total's
ratio to the default render scale (0.5) is printed beside each. Medians of the clicks; the
machine is 2 shared cores: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))

PARTS = ("click -> callback", "callback -> handled", "handled -> update", "update -> DOM", "total")
CLICK = """([label, want]) => new Promise((resolve, reject) => {
  const b = Array.from(document.querySelectorAll('button')).find(x => x.innerText.trim() === label);
  if (!b) { reject('no button ' + label); return; }
  const re = new RegExp(want);
  const done = () => { if (re.test(document.body.innerText)) { obs.disconnect();
    resolve([t0, performance.timeOrigin + performance.now()]); } };
  const obs = new MutationObserver(done);
  obs.observe(document.body, {childList: true, subtree: true, characterData: true});
  const t0 = performance.timeOrigin + performance.now(); b.click();
  setTimeout(() => { obs.disconnect(); reject('timed out: ' + want); }, 20000);
})"""


def measure(render_scale: float, burners: int, clicks: int) -> np.ndarray:
    """(clicks x 5) seconds: the four parts and the total of each click."""
    from playwright.sync_api import sync_playwright

    from browser_util import Burners, Live, button, launch, wait_for
    from study import runner as R

    tmp = Path(tempfile.mkdtemp(prefix="bench-where-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "BW", root=tmp / "sessions", order=["K", "G", "KG"], preview="off")
    live = Live(runner)
    fe = live.fe
    marks: dict = {}
    record = fe.record_keyframe

    def timed_record():
        marks["callback"] = time.time()
        ok = record()
        marks["handled"] = time.time()
        return ok

    fe.record_keyframe = timed_record
    rows = []
    try:
        with Burners(burners), sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = ctx.new_page()
            sep = "&" if "?" in live.url else "?"
            page.goto(f"{live.url}{sep}fixedDpr={render_scale}")
            page.wait_for_selector("text=Welcome", timeout=60000)
            runner.handle(R.Next())  # -> practice, kinesthetic
            button(page, "New demonstration").wait_for(timeout=60000)
            page.wait_for_timeout(2000)
            controls = fe.controller_page()
            kin = controls._kin

            def timed_kin(v, paused):
                kin(v, paused)
                cur = v.get("current_demonstration")
                if cur is not None and len(cur) != marks.get("n"):
                    marks["n"], marks["update"] = len(cur), time.time()

            controls._kin = timed_kin
            button(page, "New demonstration").click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 30, "a demonstration", page)
            page.wait_for_timeout(1000)
            for _ in range(clicks):
                n = len(runner.view()["current_demonstration"]) + 1
                t0, seen = (x / 1e3 for x in page.evaluate(CLICK, ["Record keyframe", f"{n} keyframe\\(s\\) recorded"]))
                rows.append([marks["callback"] - t0, marks["handled"] - marks["callback"],
                             marks["update"] - marks["handled"], seen - marks["update"], seen - t0])
                page.wait_for_timeout(400)
            ctx.close()
    finally:
        live.close()
    return np.asarray(rows)


def measure_reload(burners: int, reloads: int = 3) -> np.ndarray:
    """(reloads x 3) seconds after `page.reload()`: load event, connect callback, first control."""
    from playwright.sync_api import sync_playwright

    from browser_util import Burners, Live, button, launch
    from study import runner as R

    tmp = Path(tempfile.mkdtemp(prefix="bench-reload-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "BR", root=tmp / "sessions", order=["K", "G", "KG"], preview="off")
    live = Live(runner)
    fe = live.fe
    connects: list[float] = []
    on_connect = fe._on_connect

    def timed_connect(client):
        connects.append(time.perf_counter())
        on_connect(client)

    cbs = fe.server._client_connect_cb  # viser keeps its connect callbacks in this list
    cbs[cbs.index(on_connect)] = timed_connect
    rows = []
    try:
        with Burners(burners), sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = ctx.new_page()
            page.goto(live.url)
            page.wait_for_selector("text=Welcome", timeout=60000)
            runner.handle(R.Next())
            button(page, "New demonstration").wait_for(timeout=60000)
            for _ in range(reloads):
                t0 = time.perf_counter()
                page.reload(wait_until="load")
                t_load = time.perf_counter()
                button(page, "New demonstration").wait_for(timeout=60000)
                rows.append([t_load - t0, connects[-1] - t0, time.perf_counter() - t0])
            ctx.close()
    finally:
        live.close()
    return np.asarray(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--burners", default="0,4", help="comma-separated numbers of CPU-bound processes")
    ap.add_argument("--render-scales", default="0.05,0.5,1", help="comma-separated fixedDpr values")
    ap.add_argument("--clicks", type=int, default=9)
    args = ap.parse_args()
    scales = [float(x) for x in args.render_scales.split(",")]
    for b in (int(x) for x in args.burners.split(",")):
        results = {s: np.median(measure(s, b, args.clicks), axis=0) * 1e3 for s in scales}
        base = results.get(0.5, next(iter(results.values())))[-1]
        print(f"\n{b} CPU-bound processes beside it, load average {os.getloadavg()[0]:.1f} (medians, ms)")
        print(f"{'render scale':>14s} " + " ".join(f"{p:>20s}" for p in PARTS) + "   total / scale 0.5")
        for s, r in results.items():
            print(f"{s:14.2f} " + " ".join(f"{x:20.1f}" for x in r) + f"   {r[-1] / base:.2f}")
        r = np.median(measure_reload(b), axis=0)
        print(f"reload -> load event {r[0]:.2f} s, -> connect callback {r[1]:.2f} s, -> first control {r[2]:.2f} s")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
