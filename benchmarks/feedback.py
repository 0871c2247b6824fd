"""Live feedback's speed as a participant feels it (issue 13): edit -> meter.

    python benchmarks/feedback.py              # runner and browser
    python benchmarks/feedback.py --no-browser # runner only
    python benchmarks/feedback.py --workers 0  # evaluations in the page's process (no ckf.feedback_pool)

Same run, same machine, same edits (a 3-keyframe platter skill whose boxes are resized in turn,
alternately enlarged and shrunk, so every edit is a new skill and the incremental evaluator
replans one c-keyframe's segments):

- baseline: `ckf.feedback.FeedbackEvaluator.evaluate` alone on the same skill sequence (its CPU);
- runner: a real `Runner` in a feedback condition (thread mode, as the browser uses it): the
  GuiResize event handled -> the /feedback result logged (wall), p50/p90, and how long
  `handle()` itself took (the event loop must not wait for the evaluation);
- browser: headless Debian chromium at 1280x800 on the viser page (`study.teach`): the typed
  size applied with "Apply typed values" -> the meter's text on the page shows the new score
  (wall), p50/p90. Target (issue 13): p50 <= 300 ms.

Figures are printed as ratios against the baseline measured in the same run. 2 shared cores:
medians, with the load average.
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

PROTOCOL = str(HERE.parent / "protocols" / "robustness-feedback.toml")
ORDER = ("GF", "G", "KGF", "KG")


def pct(xs, q):
    return float(np.percentile(xs, q)) if len(xs) else None


def edit_sizes(n: int) -> list[tuple[int, list[float]]]:
    """(keyframe index, new half-extents) for n edits: each keyframe grows, then shrinks, in turn."""
    from ckf.planning import skill_from_natural

    small = skill_from_natural("platter", scale=0.3).keyframes
    big = skill_from_natural("platter", scale=1.0).keyframes
    out = []
    for i in range(n):
        k = i % len(small)
        size = (big if (i // len(small)) % 2 == 0 else small)[k].half_extents * (1.0 + 0.01 * i)  # never a repeat
        out.append((k, size.tolist()))
    return out


def start_skill():
    from ckf.planning import skill_from_natural
    return skill_from_natural("platter", scale=0.3)


def measure_baseline(n: int) -> dict:
    from ckf.feedback import FeedbackEvaluator
    from ckf.skill import Skill

    fb = FeedbackEvaluator("platter")
    s = start_skill()
    fb.evaluate(s)
    cpu, wall = [], []
    for k, size in edit_sizes(n):
        kfs = list(s.keyframes)
        kfs[k] = kfs[k].replace(half_extents=np.asarray(size))
        s = Skill(s.name, s.task, tuple(kfs))
        r = fb.evaluate(s)
        cpu.append(r.cpu_s)
        wall.append(r.wall_s)
    return {"evaluator_cpu_s": cpu, "evaluator_wall_s": wall}


def _runner(root: Path, pid: str, **kw):
    from study import runner as R

    r = R.Runner(PROTOCOL, pid, root, order=ORDER, preview="off", **kw)
    r.handle(R.Next())
    r.handle(R.Next())
    assert r.phase == "teaching" and r.view()["feedback"] == "robustness"
    for kf in start_skill().keyframes:
        r.handle(R.GuiCreate(center=kf.center.tolist(), half_extents=kf.half_extents.tolist(),
                             orientation=kf.orientation.tolist(), hand=kf.hand))
    assert r.feedback.wait(60)
    t_end = time.monotonic() + 60  # the feedback workers (ckf.feedback_pool) start in the background
    while os.environ.get("CKF_FEEDBACK_WORKERS") != "0" and time.monotonic() < t_end:
        pool = r.feedback._pools.get("platter")
        if pool is not None and pool.ready():
            break
        time.sleep(0.1)
    return r


def measure_runner(n: int, root: Path) -> dict:
    from study import runner as R

    r = _runner(root, "BR")
    got: list[tuple[float, str]] = []
    r.subscribe(lambda note: got.append((time.perf_counter(), note.data.get("skill_hash")))
                if note.kind == "feedback_result" else None)
    lat, handle = [], []
    try:
        for k, size in edit_sizes(n):
            r.handle(R.GuiSelect(k))
            t = time.perf_counter()
            r.handle(R.GuiResize(size))
            handle.append(time.perf_counter() - t)
            h = r.skill.content_hash()
            t_end = time.monotonic() + 30
            while time.monotonic() < t_end and not any(sh == h and tt >= t for tt, sh in got):
                time.sleep(0.001)
            hit = next(tt for tt, sh in got if sh == h and tt >= t)
            lat.append(hit - t)
            time.sleep(0.05)  # a participant's next edit comes later than that
    finally:
        pooled = r.feedback.pool_evaluations
        r.close()
    return {"runner_edit_to_result_s": lat, "runner_handle_s": handle, "runner_pool_evaluations": pooled}


#: records when each evaluation's result appears on the page (the panel's data-fb attribute), in
#: the browser's own clock (Date.now(), the same machine clock as Python's time.time())
SEEN = """window.__fb = {};
new MutationObserver(() => { document.querySelectorAll('[data-fb]').forEach(e => {
  const k = e.getAttribute('data-fb'); if (!(k in window.__fb)) window.__fb[k] = Date.now(); }); })
  .observe(document, {subtree: true, childList: true, characterData: true, attributes: true});
window.__frames = [];
(function tick(t) { window.__frames.push(t); if (window.__frames.length > 20000) window.__frames.shift();
  requestAnimationFrame(tick); })(performance.now());"""


def measure_browser(n: int, root: Path) -> dict:
    from playwright.sync_api import sync_playwright

    from browser_util import Live, button, launch, open_tab, wait_for
    from study import runner as R

    r = _runner(root, "BB")
    stamps: dict[str, list] = {"skill": [], "feedback_result": []}
    r.subscribe(lambda note: stamps[note.kind].append((time.time(), note.data.get("skill_hash") or
                                                       (note.data.get("skill") and None)))
                if note.kind in stamps else None)
    live = Live(r)
    fe = live.fe
    lat, to_edit, to_result, to_push = [], [], [], []
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, root / "profile")
            page = open_tab(ctx, live.url, "Create keyframe", init=(SEEN,))
            page.get_by_text("Your skill works in", exact=False).first.wait_for(timeout=30000)
            fe.act(R.GuiSelect(0))
            page.wait_for_timeout(500)
            page.get_by_text("Type exact values (cm, degrees)").click()  # the folder opens
            for k, size in edit_sizes(n):
                fe.act(R.GuiSelect(k))
                page.wait_for_timeout(500)
                for axis, h in zip("xyz", size):
                    page.get_by_label(f"size {axis} (cm)", exact=True).fill(f"{200 * h:.2f}")
                before = r.feedback.count
                b = button(page, "Apply typed values")
                b.hover()
                t = time.time()
                b.click()
                wait_for(lambda: r.feedback.count > before, 20, "the evaluation request", page)
                want = r.skill.content_hash()
                res = wait_for(lambda: (r.view()["feedback_result"] or {}).get("skill_hash") == want
                               and r.view()["feedback_result"], 30, "the result", page)
                key = str(res["request_id"])
                seen = wait_for(lambda: page.evaluate(f"window.__fb['{key}']"), 20, "the meter on the page", page)
                lat.append(seen / 1000.0 - t)
                to_edit.append(next(tt for tt, _ in stamps["skill"] if tt >= t) - t)
                pushed = wait_for(lambda: [tt for tt, rid in fe.metrics["feedback_shown"] if str(rid) == key], 5,
                                  "the push", page)
                to_push.append(pushed[0] - t)
                to_result.append(next(tt for tt, h in stamps["feedback_result"] if tt >= t and h == want) - t)
                page.wait_for_timeout(300)
            frames = page.evaluate("window.__frames")
            ctx.close()
    finally:
        live.close()
    gaps = np.diff(np.asarray(frames[len(frames) // 4:], float)) / 1000.0  # the page's frame times, edits included
    return {"browser_frame_s": gaps.tolist(), "browser_push_to_meter_s": [a - b for a, b in zip(lat, to_push)],
            "browser_edit_to_meter_s": lat, "browser_click_to_edit_s": to_edit,
            "browser_click_to_result_s": to_result, "browser_click_to_push_s": to_push}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edits", type=int, default=12)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--workers", type=int, default=None,
                    help="feedback worker processes (CKF_FEEDBACK_WORKERS; 0: evaluate in the page's process)")
    a = ap.parse_args(argv)
    if a.workers is not None:
        os.environ["CKF_FEEDBACK_WORKERS"] = str(a.workers)
    tmp = Path(tempfile.mkdtemp(prefix="bench-feedback-"))
    os.environ["HOME"] = str(tmp / "home")
    res = {"load_average": os.getloadavg(), "edits": a.edits}
    res.update(measure_baseline(a.edits))
    res.update(measure_runner(a.edits, tmp / "runner"))
    if not a.no_browser:
        res.update(measure_browser(a.edits, tmp / "browser"))
    base = pct(res["evaluator_wall_s"], 50)
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    from ckf.feedback_pool import default_workers

    print(f"load average {res['load_average'][0]:.2f}; {a.edits} one-keyframe edits, platter, 15 practice scenes; "
          f"feedback workers {default_workers()} (runner: {res['runner_pool_evaluations']} of the evaluations on them)")
    for key, label in (("evaluator_cpu_s", "evaluator alone, CPU"), ("evaluator_wall_s", "evaluator alone, wall (baseline)"),
                       ("runner_handle_s", "runner: handle(GuiResize) returns"),
                       ("runner_edit_to_result_s", "runner: edit -> /feedback result"),
                       ("browser_click_to_edit_s", "browser: Apply -> the edit in the runner"),
                       ("browser_click_to_result_s", "browser: Apply -> /feedback result"),
                       ("browser_click_to_push_s", "browser: Apply -> the panel's new text sent"),
                       ("browser_edit_to_meter_s", "browser: Apply -> meter shows the score"),
                       ("browser_push_to_meter_s", "browser: text sent -> meter shows it"),
                       ("browser_frame_s", "browser: the page's frame time (rAF)")):
        xs = res.get(key)
        if not xs:
            continue
        p50 = pct(xs, 50)
        print(f"  {label:42s} p50 {1000 * p50:7.1f} ms  p90 {1000 * pct(xs, 90):7.1f} ms  "
              f"({p50 / base:5.2f} x baseline)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
