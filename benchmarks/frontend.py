"""Speed of the participant's page as a participant feels it (issue 10's figures).

    python benchmarks/frontend.py                              # the viser front end
    python benchmarks/frontend.py --studio-tree /tmp/studio-tree   # and the retired Studio one, same run

Headless Debian chromium at 1280x800 (device scale 1, SwiftShader), a real runner:
- frames/s (requestAnimationFrame) while the hand's gizmo is dragged;
- button-to-log: click on "Record keyframe" -> its record written to the session log, p50/p90;
- drag-to-arm: each mouse move of a hand drag -> the arm at the new joints, p50/p90, twice: from
  the benchmark's `page.mouse.move` call (includes the Playwright driver's round trip to the
  browser and back, which no participant has) and from the pointer event's own time stamp in
  the page to the arm's pose sent by the server (`pointer_to_arm_sent_s`; the browser draws it on
  its next frame);
- drag-to-log: a box's drag released -> its edit written to the log, p50/p90;
- preview click-to-motion: click on "Preview" -> the arm's first animated pose, p50/p90.
Targets (issue 10): >= 20 frames/s, button-to-log p50 <= 100 ms, drag-to-arm p50 <= 100 ms,
preview click-to-motion p50 <= 300 ms. The Studio figures come from `frontend_studio.py` run on
an exported tree that still has the Studio plugins (see its docstring); printed as ratios.

    python benchmarks/frontend.py --budgets [--burners 4] [--rounds 7]

measures issue 22's latency budgets in the browser itself (each time from the page's own clock,
the click dispatched in the page, to the moment a MutationObserver sees the result in the DOM;
no Playwright round trip), medians, with `--burners` CPU-bound processes beside it (default 4):
button -> page text (Record keyframe -> "N keyframe(s) recorded"), experimenter Next -> the
participant's banner (two tabs, one wall clock), reload -> first control, and drag step -> arm
pose sent (the pointer event's stamp to the server's send, as above). Edit -> meter is
`benchmarks/feedback.py` (it needs a protocol with live feedback).

    python benchmarks/frontend.py --parts base,no_grid,no_static --render-scale 0.75

measures instead frames/s of ONE page during hand drags with parts of the scene switched off
(or redrawn) live between drags, so that every part is measured on the same page and moment.
The machine is 2 shared cores: quote medians, and the load average printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))


POINTER_STAMPS = ("window.__moves = []; window.addEventListener('pointermove', "
                  "e => window.__moves.push(performance.timeOrigin + e.timeStamp), {capture: true});")


def pct(xs, q):
    return float(np.percentile(xs, q)) if len(xs) else None


def log_times(runner):
    out: list[tuple[float, str, str]] = []
    orig = runner._log

    def _log(record):
        r = orig(record)
        out.append((time.perf_counter(), record.channel, str(r.get("event"))))
        return r

    runner._log = _log
    return out


def measure_viser(n_clicks: int = 9, n_drags: int = 3, frontend_kw: dict | None = None) -> dict:
    from playwright.sync_api import sync_playwright

    from browser_util import FRAME_COUNTER, Live, button, edit_one_reachable_box, launch, project, wait_for
    from test_browser_e2e import plane_drag
    from study import runner as R
    from study.teach import geometry

    tmp = Path(tempfile.mkdtemp(prefix="bench-viser-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "B2", root=tmp / "sessions", order=["KG", "G", "K"])
    runner.handle(R.Next())  # practice, K-GUI
    times = log_times(runner)
    live = Live(runner, **(frontend_kw or {}))
    fe = live.fe
    res: dict = {"front_end": "viser", "frontend_kw": frontend_kw or {}}
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = ctx.new_page()
            page.add_init_script(FRAME_COUNTER)
            # each pointer move's own time stamp, on the machine's wall clock (the page and this process
            # share it): the participant's move as the browser got it, without the Playwright driver's
            # round trip that `page.mouse.move` adds before and after it
            page.add_init_script(POINTER_STAMPS)
            t0 = time.perf_counter()
            page.goto(live.url)
            button(page, "New demonstration").wait_for(timeout=60000)
            res["load_to_first_control_s"] = time.perf_counter() - t0
            page.wait_for_timeout(1500)

            click_t: list[float] = []

            def click_to_log(name, channel, event):
                n0 = sum(1 for _, c, e in times if c == channel and e == event)
                box = button(page, name).bounding_box()
                x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
                page.mouse.move(x, y)
                t = time.perf_counter()
                page.mouse.click(x, y)  # (no Playwright actionability waits: those take frames)
                if name == "Record keyframe":
                    click_t.append(t)
                hits = wait_for(lambda: [tt for tt, c, e in times if c == channel and e == event][n0:], 20,
                                f"{name} in the log", page)
                return hits[0] - t

            lat = [click_to_log("New demonstration", "/teach/kinesthetic", "demonstration_started")]
            cam = live.client().camera
            w = fe.world
            # drag-to-arm: each mouse move of a drag -> the arm drawn at new joints (qpos changes)
            arm, fps, stages, pointer_arm = [], [], [], []
            wall = time.time() - time.perf_counter()  # perf_counter -> wall clock
            guide = fe.controller_page().hand  # (stages: absent in trees before the perf branch)
            for k in range(n_drags):
                pos, quat = w.fk(w.qpos)
                m = geometry.matrix(quat)
                a = project(cam, pos)
                tip = project(cam, pos + 0.75 * 0.22 * m[:, k % 2])
                d = np.subtract(tip, a)
                d /= np.linalg.norm(d)
                page.mouse.move(*tip)
                page.wait_for_timeout(200)
                page.mouse.down()
                page.evaluate("window.__moves = []")
                f0, tf = page.evaluate("window.__frames"), time.perf_counter()
                n_st = len(getattr(guide, "stages", ()))
                for i in range(1, 16):
                    q0 = w.qpos.copy()
                    t = time.perf_counter()
                    page.mouse.move(tip[0] + 4 * i * d[0] * (1 if k < 2 else -1), tip[1] + 4 * i * d[1] * (1 if k < 2 else -1))
                    t_end = t + 2.0
                    while time.perf_counter() < t_end and np.array_equal(w.qpos, q0):
                        time.sleep(0.002)
                    if not np.array_equal(w.qpos, q0):
                        arm.append(time.perf_counter() - t)
                        st = next((x for x in list(getattr(guide, "stages", ())) if x[0] > t), None)
                        if st is not None:  # mouse -> callback, callback -> loop step, IK, pose sent
                            stages.append((st[0] - t, st[1] - st[0], st[2] - st[1], st[3] - st[2]))
                    page.wait_for_timeout(30)
                fps.append((page.evaluate("window.__frames") - f0) / (time.perf_counter() - tf))
                # pointer move (browser's stamp) -> the first arm pose sent after it (server), per move
                moves = sorted(page.evaluate("window.__moves"))
                sent = [wall + x[3] for x in list(getattr(guide, "stages", ()))[n_st:]]
                for m0 in moves:
                    after = [x for x in sent if x > m0 / 1e3]
                    if after:
                        pointer_arm.append(after[0] - m0 / 1e3)
                page.mouse.up()
                page.wait_for_timeout(300)
            res["fps_during_drag"] = float(np.median(fps))
            # the 3D view's drawing buffer (the render scale at work) and the page's URL
            res["canvas_px"] = page.evaluate("Array.from(document.querySelectorAll('canvas')).map(c => [c.width, "
                                             "c.height]).sort((a, b) => b[0] * b[1] - a[0] * a[1])[0]")
            res["url_query"] = page.evaluate("window.location.search")
            res["drag_to_arm_s"] = arm
            res["drag_stages_s"] = stages
            res["pointer_to_arm_sent_s"] = pointer_arm
            res["link_updates_sent"] = getattr(w, "updates_sent", None)
            for _ in range(n_clicks - 1):
                lat.append(click_to_log("Record keyframe", "/teach/kinesthetic", "keyframe_recorded"))
            res["button_to_log_s"] = lat
            # of which: the click -> its callback in Python (Record keyframe clicks only)
            res["button_to_callback_s"] = [c - t for t, c in zip(click_t, fe.metrics["record_click"][-len(click_t):])]
            button(page, "End demonstration").click()
            wait_for(lambda: runner.view()["demonstrations"] == 1, 30, "the demonstration", page)
            edit_one_reachable_box(page, fe, runner)  # a box of our own: drags, then previews
            edit = []
            for k in range(n_drags):
                kf = runner.skill.keyframes[0]
                ed = fe.controller_page().editor
                wait_for(lambda: ed.kf is not None and np.allclose(ed.kf["center"], kf.center), 10, "handles", page)
                page.wait_for_timeout(400)
                n0 = sum(1 for _, c, e in times if c == "/teach/gui" and e in ("moved", "rotated"))
                plane_drag(page, cam, kf.center, kf.rotation, (0, 1), along=1, pixels=50.0 if k % 2 == 0 else -50.0)
                t = time.perf_counter()  # the mouse was released
                hits = wait_for(lambda: [tt for tt, c, e in times if c == "/teach/gui" and e in ("moved", "rotated")]
                                [n0:], 10, "the edit in the log", page)
                edit.append(hits[0] - t)
            res["drag_release_to_log_s"] = edit
            # a fresh box where it plans: the drags above may also have turned the box or its hand (the
            # first version of this benchmark only moved it back, and every preview then failed
            # "outside_workspace", so no motion was ever timed)
            print("after the drags:", runner.view().get("skill", {}).get("keyframes"))
            fe.act(R.GuiDelete(index=0))
            fe.act(R.GuiCreate(center=[0.45, 0.0, 0.12], half_extents=[0.04] * 3))
            fe.act(R.GuiSelect(0))
            prev, results, outcomes = [], [], []
            runner.subscribe(lambda n: outcomes.append(n.data) if n.kind == "preview_result" else None)
            for _ in range(3):
                n0 = len(fe.metrics["preview_motion"])
                r0 = sum(1 for _, c, e in times if c == "/preview" and e == "result")
                wait_for(lambda: not fe.animating and not runner.view()["preview_pending"], 60, "idle", page)
                box = button(page, "Preview").bounding_box()
                x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
                page.mouse.move(x, y)
                t = time.perf_counter()
                page.mouse.click(x, y)
                hit = wait_for(lambda: [tt for tt, c, e in times if c == "/preview" and e == "result"][r0:], 60,
                               "the preview's result", page)
                results.append(hit[0] - t)
                page.wait_for_timeout(500)
                if len(fe.metrics["preview_motion"]) > n0:  # a plan that moves (a failed one may not)
                    prev.append(fe.metrics["preview_motion"][n0] - t)
            res["preview_click_to_motion_s"] = prev
            res["preview_click_to_result_s"] = results
            res["preview_outcomes"] = [{"success": (o.get("plan") or {}).get("success"), "error": o.get("error"),
                                        "reason": (o.get("plan") or {}).get("reason"),
                                        "waypoints": len((o.get("plan") or {}).get("times") or []),
                                        "failed_keyframe": (o.get("plan") or {}).get("failed_keyframe"),
                                        "detail": (o.get("plan") or {}).get("detail"),
                                        "keyframes": (o.get("plan") or {}).get("keyframes")}
                                       for o in outcomes]
            ctx.close()
    finally:
        live.close()
    return res


#: scene parts switched live by `measure_parts` (on: the part off / changed)
PARTS = ("base", "no_grid", "no_static", "no_arm", "lights_off", "toon")


def _switch(fe, part: str, on: bool) -> None:
    from study.teach import world as W

    w = fe.world
    if part == "no_grid":
        for n in w.nodes:
            if "Grid" in type(n).__name__:
                n.visible = not on
    elif part == "no_static":
        for n in w.nodes:
            if n.name.startswith(W.STATIC_ROOT):
                n.visible = not on
    elif part == "no_arm":
        for f in w.frames.values():
            f.visible = not on
    elif part == "lights_off":
        fe.server.scene.configure_default_lights(enabled=not on, cast_shadow=False)
    elif part == "toon":  # the world redrawn with toon materials (arm and static scene)
        W.STATIC_MATERIAL = W.MESH_MATERIAL = "toon3" if on else "standard"
        with fe.lock:
            q = fe.world.qpos.copy()
            fe.world.remove()
            fe.world = W.World(fe.server.scene, w.task)
            fe.world.pose(q, "open", force=True)
            fe.controller_page().hand.world = fe.world


def measure_parts(parts: list[str], rounds: int = 2, frontend_kw: dict | None = None, query: str = "") -> dict:
    """Frames/s of one page during hand drags, parts of the scene switched on the server between
    drags (the same page, machine and moment for every part: differences are the parts')."""
    from playwright.sync_api import sync_playwright

    from browser_util import FRAME_COUNTER, Live, button, launch, project
    from study import runner as R
    from study.teach import geometry

    tmp = Path(tempfile.mkdtemp(prefix="bench-parts-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "B3", root=tmp / "sessions", order=["KG", "G", "K"])
    runner.handle(R.Next())
    live = Live(runner, **(frontend_kw or {}))
    fe = live.fe
    out: dict[str, list[float]] = {}
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = ctx.new_page()
            page.add_init_script(FRAME_COUNTER)
            page.goto(live.url + query)
            button(page, "New demonstration").wait_for(timeout=60000)
            page.wait_for_timeout(1500)
            cam = live.client().camera
            for rnd in range(rounds):
                for part in parts:
                    _switch(fe, part, True)
                    page.wait_for_timeout(600)
                    fps = []
                    for k in range(2):
                        w = fe.world
                        pos, quat = w.fk(w.qpos)
                        m = geometry.matrix(quat)
                        a, tip = project(cam, pos), project(cam, pos + 0.75 * 0.22 * m[:, k % 2])
                        d = np.subtract(tip, a) / np.linalg.norm(np.subtract(tip, a))
                        page.mouse.move(*tip)
                        page.wait_for_timeout(200)
                        page.mouse.down()
                        f0, t0 = page.evaluate("window.__frames"), time.perf_counter()
                        for i in range(1, 21):  # out and back
                            s = 3 * (i if i <= 10 else 20 - i)
                            page.mouse.move(tip[0] + s * d[0], tip[1] + s * d[1])
                            page.wait_for_timeout(30)
                        fps.append((page.evaluate("window.__frames") - f0) / (time.perf_counter() - t0))
                        page.mouse.up()
                        page.wait_for_timeout(300)
                    _switch(fe, part, False)
                    out.setdefault(part, []).append(round(float(np.median(fps)), 1))
                    print(f"round {rnd + 1} {part:12s} {np.median(fps):5.1f} frames/s  load {os.getloadavg()[0]:.1f}",
                          flush=True)
            canvas = page.evaluate("Array.from(document.querySelectorAll('canvas')).map(c => [c.width, c.height])"
                                   ".sort((a, b) => b[0] * b[1] - a[0] * a[1])[0]")
            print(f"3D view drawn at {canvas} px (URL query {page.evaluate('window.location.search')!r})")
            ctx.close()
    finally:
        live.close()
    return out


#: in the page: click the button `label` and resolve with ms from the click to the first moment the
#: body's text matches `want` (a regular expression)
CLICK_TO_TEXT = """([label, want]) => new Promise((resolve, reject) => {
  const b = Array.from(document.querySelectorAll('button')).find(x => x.innerText.trim() === label);
  if (!b) { reject('no button ' + label); return; }
  const re = new RegExp(want); const t0 = performance.now();
  const done = () => { if (re.test(document.body.innerText)) { obs.disconnect(); resolve(performance.now() - t0); } };
  const obs = new MutationObserver(done);
  obs.observe(document.body, {childList: true, subtree: true, characterData: true});
  b.click();
  setTimeout(() => { obs.disconnect(); reject('timed out: ' + want); }, 20000);
})"""
#: in the page: from now on, note in window.__seenAt the wall-clock ms (timeOrigin + now) when the
#: banner's text first matches `want` (returns at once)
WATCH_BANNER = """(want) => { window.__seenAt = null; const re = new RegExp(want);
  const done = () => { const el = document.querySelector('.ckf-banner');
    if (el && re.test(el.innerText)) { obs.disconnect(); window.__seenAt = performance.timeOrigin + performance.now(); } };
  const obs = new MutationObserver(done);
  obs.observe(document.body, {childList: true, subtree: true, characterData: true}); }"""
BUDGETS_MS = {"button_to_page": 100, "next_to_participant": 300, "reload_to_controls": 2000,
              "pointer_to_arm_sent": 100}


def measure_budgets(rounds: int = 7, burners: int = 4) -> dict:
    """Issue 22's budgets, each timed in the browser; `burners` CPU-bound processes beside it."""
    from playwright.sync_api import sync_playwright

    from browser_util import Burners, Live, button, launch, project, wait_for
    from study import runner as R
    from study.teach import geometry

    tmp = Path(tempfile.mkdtemp(prefix="bench-budgets-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "B4", root=tmp / "sessions", order=["K", "G", "KG"], preview="off")
    live = Live(runner)
    fe = live.fe
    out: dict[str, list[float]] = {k: [] for k in BUDGETS_MS}
    try:
        with Burners(burners), sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = ctx.new_page()
            page.add_init_script(POINTER_STAMPS)
            exp = ctx.new_page()
            exp.goto(live.experimenter_url)
            page.goto(live.url)
            page.wait_for_selector("text=Welcome", timeout=60000)
            # experimenter Next -> the participant's banner (both tabs share the machine's wall clock)
            want = {"introduction": "Practice", "practice": "Teaching", "teaching": "Questions",
                    "survey": "Practice"}

            def nexts(n: int) -> None:
                for _ in range(n):
                    if runner.phase not in want:
                        return
                    before, target = runner.phase, want[runner.phase]
                    page.evaluate(WATCH_BANNER, f"^{target}")
                    exp.get_by_role("button", name=re.compile("^(Start|Next)")).wait_for(timeout=30000)
                    t_click = exp.evaluate("() => { const b = Array.from(document.querySelectorAll('button')).find("
                                           "x => /^(Start|Next)/.test(x.innerText.trim())); const t = "
                                           "performance.timeOrigin + performance.now(); b.click(); return t; }")
                    if before == "teaching":  # "End teaching now?" asks first
                        button(exp, "Yes, end teaching now").click()
                    page.wait_for_function("window.__seenAt !== null", timeout=30000)
                    out["next_to_participant"].append((page.evaluate("window.__seenAt") - t_click) / 1e3)
                    page.wait_for_timeout(800)
                    if runner.phase == "survey":
                        page.get_by_role("button", name="3", exact=True).click()
                        page.wait_for_timeout(500)

            nexts(1)  # -> practice K: the other budgets there, then practice -> teaching -> survey -> practice
            button(page, "New demonstration").wait_for(timeout=30000)
            # reload -> the first control
            for _ in range(rounds):
                t0 = time.perf_counter()
                page.reload()
                button(page, "New demonstration").wait_for(timeout=60000)
                out["reload_to_controls"].append(time.perf_counter() - t0)
            print(f"reload -> controls: {out['reload_to_controls']}", flush=True)
            page.wait_for_timeout(1500)
            if runner.view()["current_demonstration"] is None:
                button(page, "New demonstration").click()
                wait_for(lambda: runner.view()["current_demonstration"] is not None, 20, "a demonstration", page)
            # button -> page text
            for _ in range(rounds):
                n = len(runner.view()["current_demonstration"] or []) + 1
                ms = page.evaluate(CLICK_TO_TEXT, ["Record keyframe", f"{n} keyframe\\(s\\) recorded"])
                out["button_to_page"].append(ms / 1e3)
                page.wait_for_timeout(300)
            # drag step -> arm pose sent (the pointer event's stamp -> the server's send)
            cam = live.client().camera
            guide = fe.controller_page().hand
            wall = time.time() - time.perf_counter()
            for k in range(2):
                w = fe.world
                pos, quat = w.fk(w.qpos)
                m = geometry.matrix(quat)
                tip = project(cam, pos + 0.75 * 0.22 * m[:, k % 2])
                d = np.subtract(tip, project(cam, pos))
                d /= np.linalg.norm(d)
                page.mouse.move(*tip)
                page.wait_for_timeout(200)
                page.mouse.down()
                page.evaluate("window.__moves = []")
                n_st = len(guide.stages)
                for i in range(1, 16):
                    page.mouse.move(tip[0] + 4 * i * d[0], tip[1] + 4 * i * d[1])
                    page.wait_for_timeout(40)
                page.wait_for_timeout(300)
                sent = [wall + x[3] for x in list(guide.stages)[n_st:]]
                for m0 in sorted(page.evaluate("window.__moves")):
                    after = [x for x in sent if x > m0 / 1e3]
                    if after:
                        out["pointer_to_arm_sent"].append(after[0] - m0 / 1e3)
                page.mouse.up()
                page.wait_for_timeout(300)
            nexts(3)
            ctx.close()
    finally:
        live.close()
    return out


def summarize(r: dict) -> dict:
    out = {"fps_during_drag": r.get("fps_during_drag")}
    st = np.asarray(r.get("drag_stages_s") or [], float).reshape(-1, 4)
    for j, k in enumerate(("mouse_to_callback_s", "callback_to_loop_s", "ik_s", "pose_send_s")):
        out[k] = (pct(st[:, j], 50), pct(st[:, j], 90), len(st))
    for k in ("button_to_log_s", "button_to_callback_s", "drag_to_arm_s", "pointer_to_arm_sent_s", "drag_release_to_log_s",
              "preview_click_to_motion_s",
              "preview_click_to_result_s"):
        v = r.get(k) or []
        out[k] = (pct(v, 50), pct(v, 90), len(v))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--studio-tree", help="an exported tree with the Studio plugins (measured first, same run)")
    ap.add_argument("--render-scale", default=None,
                    help="the 3D view's resolution (study.teach.app.RENDER_SCALE unless given; 'auto': viser's "
                         "adaptive one)")
    ap.add_argument("--parts", help=f"comma-separated scene parts to switch in one page ({', '.join(PARTS)}): "
                                    "frames/s of each, instead of the whole benchmark")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of --parts (default 2), of --budgets (7)")
    ap.add_argument("--budgets", action="store_true", help="issue 22's latency budgets, timed in the browser")
    ap.add_argument("--burners", type=int, default=4, help="CPU-bound processes beside --budgets (default 4)")
    args = ap.parse_args()
    if args.budgets:
        print(f"load average before: {os.getloadavg()}; {args.burners} CPU-bound processes beside it")
        r = measure_budgets(max(args.rounds, 3) if args.rounds != 2 else 7, args.burners)
        print(f"load average after: {os.getloadavg()}")
        print(f"{'budget':24s} {'p50':>9s} {'p90':>9s} {'n':>4s} {'budget':>8s} {'p50/budget':>10s}")
        for k, v in r.items():
            if not v:
                print(f"{k:24s} (no samples)")
                continue
            p50, p90 = pct(v, 50) * 1e3, pct(v, 90) * 1e3
            print(f"{k:24s} {p50:7.0f}ms {p90:7.0f}ms {len(v):4d} {BUDGETS_MS[k]:6d}ms {p50 / BUDGETS_MS[k]:10.2f}")
        print(json.dumps(r))
        return
    kw: dict = {}
    if args.render_scale is not None:
        kw["render_scale"] = None if args.render_scale == "auto" else float(args.render_scale)
    if args.parts:
        parts = args.parts.split(",")
        bad = [p for p in parts if p not in PARTS]
        if bad:
            ap.error(f"--parts: unknown {bad}; known: {', '.join(PARTS)}")
        print(json.dumps(measure_parts(parts, args.rounds, kw)))
        return
    print(f"load average before: {os.getloadavg()}")
    studio = None
    if args.studio_tree:
        env = {**os.environ, "PYTHONPATH": args.studio_tree, "HOME": tempfile.mkdtemp()}
        p = subprocess.run([sys.executable, str(HERE / "frontend_studio.py")], env=env, capture_output=True,
                           text=True, timeout=1200)
        studio = json.loads(p.stdout.strip().splitlines()[-1])
    v = measure_viser(frontend_kw=kw)
    print(f"load average after: {os.getloadavg()}")
    print(f"3D view drawn at {v.get('canvas_px')} px (URL query {v.get('url_query')!r})")
    sv = summarize(v)
    ss = summarize(studio) if studio else None
    targets = {"fps_during_drag": ">= 20", "button_to_log_s": "p50 <= 0.100", "button_to_callback_s": "-", "drag_to_arm_s": "p50 <= 0.100",
               "pointer_to_arm_sent_s": "p50 <= 0.100",
               "drag_release_to_log_s": "-", "preview_click_to_motion_s": "p50 <= 0.300",
               "preview_click_to_result_s": "-", "mouse_to_callback_s": "-", "callback_to_loop_s": "-",
               "ik_s": "-", "pose_send_s": "-"}

    def fmt(x):
        if isinstance(x, tuple):
            return "-" if x[0] is None else f"p50 {x[0] * 1e3:.1f} ms, p90 {x[1] * 1e3:.1f} ms (n={x[2]})"
        return "-" if x is None else f"{x:.1f}"

    print(f"{'figure':28s} {'viser':34s} {'Studio':34s} {'viser/Studio':12s} target")
    for k in targets:
        a, b = sv.get(k), (ss.get(k) if ss else None)
        ratio = "-"
        if a is not None and b is not None:
            x, y = (a[0], b[0]) if isinstance(a, tuple) else (a, b)
            if x is not None and y:
                ratio = f"{x / y:.3g}"
        print(f"{k:28s} {fmt(a):34s} {fmt(b):34s} {ratio:12s} {targets[k]}")
    print(json.dumps({"viser": v, "studio": studio}))


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
