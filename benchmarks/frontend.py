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

    python benchmarks/frontend.py --parts base,no_grid,no_static --render-scale 0.75

measures instead frames/s of ONE page during hand drags with parts of the scene switched off
(or redrawn) live between drags, so that every part is measured on the same page and moment.
The machine is 2 shared cores: quote medians, and the load average printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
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

    def _log(channel, msg, t_mono=None):
        r = orig(channel, msg, t_mono)
        out.append((time.perf_counter(), channel, str(msg.get("event"))))
        return r

    runner._log = _log
    return out


def measure_viser(n_clicks: int = 9, n_drags: int = 3, frontend_kw: dict | None = None) -> dict:
    from playwright.sync_api import sync_playwright

    from browser_util import FRAME_COUNTER, Live, button, launch, project, wait_for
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
            button(page, "Edit the keyframes").click()
            wait_for(lambda: runner.view()["editor_open"], 30, "the editor", page)
            # a box of our own, reachable: drag-to-log on it, then previews
            fe.act(R.GuiCreate(center=[0.45, 0.0, 0.12], half_extents=[0.04] * 3))
            for i in range(len(runner.skill.keyframes) - 1):
                fe.act(R.GuiDelete(index=0))
            fe.act(R.GuiSelect(0))
            page.wait_for_timeout(1500)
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
    ap.add_argument("--rounds", type=int, default=2, help="rounds of --parts (default 2)")
    args = ap.parse_args()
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
