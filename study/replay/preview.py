"""The replay's previews: a /preview result becomes the planned tool path (world/<stage>/preview/path,
green when it plans, red when not), each c-keyframe's goal marked reached / failed / not tried, a
row saying why, and the preview's arm played along what the page showed (the executed trajectory
when there is one, else the plan)."""

from __future__ import annotations

import numpy as np

from study.log.records import PreviewRecord
from study.replay.canvas import Canvas, ReplayStage, vec
from study.replay.geometry import rgba8
from study.replay.robot import PreviewArm

OK_RGBA = rgba8((0.2, 0.8, 0.3, 1.0))
FAIL_RGBA = rgba8((0.9, 0.15, 0.15, 1.0))
UNTRIED_RGBA = rgba8((0.6, 0.6, 0.6, 1.0))


class PreviewDrawer:
    """Draws /preview records into their stage and hands their trajectories to the preview's arm."""

    def __init__(self, canvas: Canvas, arm: PreviewArm):
        self.canvas, self.out, self.arm = canvas, canvas.out, arm

    def on_preview(self, m: PreviewRecord, st: ReplayStage | None) -> None:
        """A preview requested, started or its result (plan, outcomes, execution)."""
        import rerun as rr

        c = self.canvas
        ev = m.event
        if ev != "result":
            c.text_row("events/preview", f"preview {ev} (skill {m.skill_hash})")
            return
        if not isinstance(m.plan, dict):
            c.text_row("events/preview", f"preview result without a plan: {m.error or 'no plan'}", "WARN")
            return
        from ckf.planning import Plan, hands_at  # lazily: ckf.planning imports MuJoCo

        plan = Plan.from_dict(m.plan)
        ok, fk = plan.success, plan.failed_keyframe
        msg = ("preview ok" if ok else
               f"preview failed at c-keyframe {fk + 1 if isinstance(fk, int) else '?'}: {plan.reason}")
        c.text_row("events/preview", msg, "INFO" if ok else "WARN")
        if st is None:
            return
        q, times = plan.qpos, plan.times
        if len(times) != len(q):
            times = np.arange(len(q)) * 0.1
        root = f"{st.root}/preview"
        if len(q):
            path = c.geom.tool_positions(c.scene().kin, q)
            self.out.log(f"{root}/path", rr.LineStrips3D([path], colors=[OK_RGBA if ok else FAIL_RGBA], radii=0.003))
        else:
            self.out.clear(f"{root}/path")
        pts, colors, labels = [], [], []
        for o in plan.keyframes:
            i = o.index
            g = vec(o.goal_position, 3)
            if g is None and 0 <= i < len(st.skill):
                g = st.skill[i].center
            if g is None:
                continue
            good = o.success
            tried = good or (isinstance(fk, int) and i == fk)
            pts.append(g)
            colors.append(OK_RGBA if good else FAIL_RGBA if tried else UNTRIED_RGBA)
            labels.append(f"{i + 1}: " + ("ok" if good else (o.reason or "failed")))
        self.out.log(f"{root}/keyframes", rr.Points3D(np.array(pts).reshape(-1, 3), colors=colors, labels=labels,
                                                      radii=0.012))
        ex = m.execution if isinstance(m.execution, dict) else {}
        if ex:
            c.text_row("events/preview", f"executed: {ex.get('summary') or ex.get('reason') or ''} "
                                         f"(task {'done' if ex.get('done') else 'not done'})",
                       "INFO" if ex.get("done") else "WARN")
        if self.out.in_range:
            c.counts["previews"] += 1
            try:
                ex_q = np.asarray(ex.get("qpos") or [], dtype=float).reshape(-1, 6)
                ex_t = np.asarray(ex.get("times") or [], dtype=float).reshape(-1)
            except (TypeError, ValueError):
                ex_q, ex_t = np.zeros((0, 6)), np.zeros(0)
            if len(ex_t) >= 2 and len(ex_t) == len(ex_q):  # what the page played: the executed arm
                q, times = ex_q, ex_t
            if len(q):
                if len(ex_t) >= 2 and times is ex_t:
                    hands = [h if h in ("open", "closed") else "open" for h in (ex.get("hand") or [])]
                    hands = (hands + ["open"] * len(times))[:len(times)]
                else:
                    hands = hands_at(times, plan.hand_events)
                end = self.arm.play(times, q, hands)
                if ex and st.objects is not None:
                    self.arm.objects.add(st.objects.spec, self.out.t, self.out.wall, ex, end)
