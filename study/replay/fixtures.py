"""Made-up session logs for the replay's tests and benchmark (docs/log-format.md, every channel).

`write_demo_session(folder, ...)` writes `<folder>/<participant>/session.mcap` with
`study.log.SessionWriter` on a fake clock: a practice, three conditions (K, G, KG in the
assignment's order) with 30 Hz robot state, kinesthetic keyframes, GUI edits, skill snapshots,
previews with plan trajectories, timer ticks, surveys. Nothing here is data from a real study.
It returns a `DemoCounts` of what it wrote, for tests to check the recording against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

T_WALL0 = 1_760_000_000.0
HOME = np.array((0.141, 3.109, 4.918, 0.464, -1.582, 2.173))


@dataclass
class DemoCounts:
    """What a made-up replay session holds: its path, messages (per channel), keyframes, skill snapshots,
    GUI events, robot states, previews and its last session time (s)."""

    path: Path
    messages: int = 0
    by_channel: dict = field(default_factory=dict)
    keyframes: int = 0
    skill_snapshots: int = 0
    gui_events: int = 0
    robot_states: int = 0
    previews: int = 0
    t_end: float = 0.0


class _Clock:
    def __init__(self):
        self.t = 0.0


def write_demo_session(folder: str | Path, participant: str = "P01", *, teaching_s: float = 60.0,
                       robot_hz: float = 30.0, order: tuple = ("K", "G", "KG"),
                       tasks: tuple = ("platter", "pour", "box"), seed: int = 0,
                       close: bool = True, protocol=None) -> DemoCounts:
    """Write a complete made-up session; `teaching_s` per condition sets its length. `protocol`
    (a study.protocol.Protocol or a TOML path; default the paper's) is recorded in the start
    record, and its teaching limit is the timer's."""
    from ckf.planning import KeyframeOutcome, Plan
    from ckf.skill import CKeyframe, Provenance, Skill
    from ckf.tasks import get_task
    from study.log import SessionWriter
    from study.log.records import (ExperimenterRecord, GuiRecord, KinestheticRecord, PhaseRecord, PreviewRecord, Record,
                                   RobotStateRecord, SessionRecord, SkillRecord, SurveyRecord, TimerRecord)
    from study.protocol import Protocol, load_protocol
    from study.session import modes as teaching_modes

    if not isinstance(protocol, Protocol):
        protocol = load_protocol(protocol or Path(__file__).resolve().parents[2] / "protocols" / "kurenkov2015.toml")
    limit = float(protocol.teaching_limit_s)
    modes = {c.id: c.mode for c in protocol.conditions}

    rng = np.random.default_rng(seed)
    clock = _Clock()
    pdir = Path(folder) / participant
    w = SessionWriter(pdir, mono=lambda: clock.t, wall=lambda: T_WALL0 + clock.t, background_flush=False)
    counts = DemoCounts(w.path)

    def put(record: Record, dt: float = 0.0) -> None:
        clock.t += dt
        w.write(record)
        counts.messages += 1
        counts.by_channel[record.channel] = counts.by_channel.get(record.channel, 0) + 1

    def qpos_at(t: float) -> list:
        return (HOME + 0.3 * np.sin(0.4 * t + np.arange(6))).tolist()

    def robot_until(t_end: float, cond):
        dt = 1.0 / robot_hz
        while clock.t + dt < t_end:
            put(RobotStateRecord.of(condition=cond, qpos=qpos_at(clock.t + dt),
                                    hand="open" if int(clock.t) % 20 < 10 else "closed"), dt)
            counts.robot_states += 1

    def plan_for(skill: Skill, task: str, ok: bool) -> dict:
        """A made-up plan as the preview logs it (Plan.to_dict()): a wave of the arm; a failing
        one stops half way, at its last c-keyframe."""
        n = 40
        times = np.linspace(0.0, 4.0, n)
        q = np.array([qpos_at(clock.t + 0.1 * i) for i in range(n)])
        failed = None if ok else len(skill.keyframes) - 1
        kfs = [KeyframeOutcome(i, good, "" if good else "unreachable", "",
                               k.center.tolist() if good else None, 3 if good else 0, 0.01)
               for i, k in enumerate(skill.keyframes) for good in [failed is None or i < failed]]
        if failed is not None:
            q = q[: n // 2]
            times = times[: n // 2]
        return Plan(ok, kfs, times, q, [(0.0, "open")], 0.2, task=task, seed=0,
                    keyframe_times=[1.0, 2.0, 3.0][:len(kfs)]).to_dict()

    put(SessionRecord.of(event="start", participant=participant, protocol=protocol.to_dict(),
                         protocol_path=protocol.path, protocol_sha256=protocol.sha256,
                         assignment={"order": list(order), "order_index": 0, "tasks": list(tasks), "method": "demo"},
                         software={"study.replay.fixtures": "1"}, simulated=True))
    put(PhaseRecord.of(event="enter", phase="introduction", condition=None, position=None, task=None), 0.5)
    put(PhaseRecord.of(event="exit", phase="introduction", condition=None, position=None, task=None), 5.0)
    put(PhaseRecord.of(event="enter", phase="practice", condition=None, position=None, task="practice"), 0.5)
    robot_until(clock.t + 5.0, None)
    put(PhaseRecord.of(event="exit", phase="practice", condition=None, position=None, task="practice"), 0.1)

    for pos, (cond, task) in enumerate(zip(order, tasks), 1):
        spec = get_task(task)
        base = {"condition": cond, "position": pos, "task": task}
        put(PhaseRecord.of(event="enter", phase="teaching", **base), 1.0)
        t_start = clock.t
        t_stop = t_start + teaching_s
        events: list[tuple[float, str]] = []
        # schedule: kinesthetic first (K, KG), then GUI (G, KG), previews throughout
        mode = teaching_modes.get(modes.get(cond, {"K": "kinesthetic", "G": "gui", "KG": "kgui"}.get(cond, "gui")))
        if mode.demonstrates:
            for d in range(2):
                events += [(t_start + teaching_s * (0.05 + 0.2 * d), f"demo_start {d}")]
                for k in range(len(spec.natural_keyframes)):
                    events.append((t_start + teaching_s * (0.07 + 0.2 * d + 0.04 * k), f"kf {d} {k}"))
                events.append((t_start + teaching_s * (0.2 + 0.2 * d), f"demo_end {d}"))
            events.append((t_start + teaching_s * 0.42, "learned"))
        if mode.edits:
            for j in range(6):
                events.append((t_start + teaching_s * (0.45 + 0.06 * j), f"gui {j}"))
        events += [(t_start + teaching_s * 0.5, "preview ok"), (t_start + teaching_s * 0.85, "preview fail")]
        for j in range(int(teaching_s // 5)):
            events.append((t_start + 5.0 * (j + 1), "tick"))
        events.sort()
        skill = Skill(f"{task}-{cond}", task, (), Provenance(kind="created"))
        demos: list[list] = []

        def snapshot(reason: str) -> None:
            put(SkillRecord.of(reason=reason, **base, skill=skill.to_dict(), skill_hash=skill.content_hash()))
            counts.skill_snapshots += 1

        for t_ev, what in events:
            if t_ev >= t_stop:
                break
            robot_until(t_ev, cond)
            clock.t = max(clock.t, t_ev)
            kind, *arg = what.split()
            if kind == "tick":
                el = clock.t - t_start
                put(TimerRecord.of(event="tick", condition=cond, elapsed_s=el, remaining_s=limit - el))
            elif kind == "demo_start":
                demos.append([])
                put(KinestheticRecord.of(event="demonstration_started", condition=cond, task=task,
                                         demonstration=int(arg[0])))
            elif kind == "kf":
                d, k = int(arg[0]), int(arg[1])
                nk = spec.natural_keyframes[k]
                p = (np.array(nk.position) + rng.normal(0, 0.01, 3)).tolist()
                demos[d].append((p, list(nk.orientation), nk.hand))
                put(KinestheticRecord.of(event="keyframe_recorded", condition=cond, task=task, demonstration=d,
                                         keyframe={"position": p, "orientation": list(nk.orientation),
                                                   "hand": nk.hand}, qpos=qpos_at(clock.t), hand=nk.hand))
                counts.keyframes += 1
            elif kind == "demo_end":
                put(KinestheticRecord.of(event="demonstration_ended", condition=cond, task=task,
                                         demonstration=int(arg[0])))
            elif kind == "learned":
                kfs = []
                for k, nk in enumerate(spec.natural_keyframes):
                    pts = np.array([dm[k][0] for dm in demos if len(dm) > k])
                    kfs.append(CKeyframe(center=pts.mean(0), rotation=[1, 0, 0, 0],
                                         half_extents=np.maximum(pts.std(0), 0.01) * 2,
                                         orientation=list(nk.orientation), hand=nk.hand))
                skill = Skill(f"{task}-{cond}", task, tuple(kfs), Provenance(kind="learned", method="kmeans"))
                snapshot("learned")
                if mode.opens_editor:  # the editor opens on the learned skill
                    snapshot("pre_edit")
            elif kind == "gui":
                j = int(arg[0])
                kfs = list(skill.keyframes)
                gbase = {"condition": cond, "task": task}
                if not kfs or (not mode.demonstrates and j < 3):
                    nk = spec.natural_keyframes[min(j, len(spec.natural_keyframes) - 1)]
                    kf = CKeyframe(center=list(nk.position), rotation=[1, 0, 0, 0],
                                   half_extents=[0.03, 0.03, 0.03], orientation=list(nk.orientation), hand=nk.hand)
                    kfs.append(kf)
                    ev = {"event": "created", "index": len(kfs) - 1, "keyframe": kf.to_dict()}
                elif j % 3 == 0:
                    put(GuiRecord.of(event="selected", **gbase, index=0, keyframe=kfs[0].to_dict()))
                    counts.gui_events += 1
                    a = math.radians(20) / 2
                    kfs[0] = kfs[0].replace(rotation=[math.cos(a), 0, 0, math.sin(a)])
                    ev = {"event": "rotated", "index": 0, "keyframe": kfs[0].to_dict()}
                elif j % 3 == 1:
                    kfs[-1] = kfs[-1].replace(center=kfs[-1].center + [0.02, 0, 0])
                    ev = {"event": "moved", "index": len(kfs) - 1, "keyframe": kfs[-1].to_dict()}
                elif len(kfs) > 2:
                    gone = kfs.pop(1)
                    ev = {"event": "deleted", "index": 1, "keyframe": gone.to_dict()}
                else:
                    kfs[0] = kfs[0].replace(half_extents=kfs[0].half_extents * 1.5)
                    ev = {"event": "resized", "index": 0, "keyframe": kfs[0].to_dict()}
                put(GuiRecord.of(**ev, **gbase))
                counts.gui_events += 1
                skill = skill.edited(kfs)
                snapshot("edit")
            elif kind == "preview" and skill.keyframes:
                asked = {"condition": cond, "task": task, "skill_hash": skill.content_hash(),
                         "request_id": counts.previews}
                put(PreviewRecord.of(event="request", **asked))
                put(PreviewRecord.of(event="result", **asked, plan=plan_for(skill, task, arg[0] == "ok")), 0.3)
                counts.previews += 1
        robot_until(t_stop, cond)
        clock.t = max(clock.t, t_stop)
        snapshot("final")
        put(PhaseRecord.of(event="exit", phase="teaching", **base, teaching_time_s=teaching_s, locked=False))
        put(PhaseRecord.of(event="enter", phase="survey", **base), 0.5)
        for i, qid in enumerate(("mental", "physical", "temporal")):
            put(SurveyRecord.of(instrument="nasa_tlx", condition=cond, question_id=qid,
                                question=f"How {qid}ly demanding was the task?", answer=int(rng.integers(1, 21))), 2.0)
        put(PhaseRecord.of(event="exit", phase="survey", **base), 1.0)
    put(PhaseRecord.of(event="enter", phase="final_survey", condition=None, position=None, task=None), 0.5)
    put(SurveyRecord.of(instrument="preference", condition=None, question_id="preference",
                        question="Which mode of teaching would you choose?", answer=order[-1]), 3.0)
    put(ExperimenterRecord.of(event="note", text="participant liked the boxes"), 1.0)
    put(SessionRecord.of(event="end", participant=participant), 1.0)
    counts.t_end = clock.t
    if close:
        w.close()
    else:
        w.flush()
    return counts
