"""Resume: where an interrupted session stands, from its log (the log is the checkpoint).

`read_resume_point(folder, participant)` reads every segment (a truncated last one salvaged)
and returns a `ResumePoint`: the protocol and assignment the session recorded, the first step
without an exit, and that step's state: in teaching the completed demonstrations, the last
skill snapshot, the editor's undo history, the teaching time spent (last tick plus activity
after it), the warning and the pause; in a survey the answers already given.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ckf.skill import Skill
from study.counterbalance import Assignment
from study.log import read_session, segment_paths
from study.protocol import Protocol, protocol_from_dict
from study.session.events import NothingToResume
from study.session.steps import Step, build_steps, mode_of, questions_for
from study.session.teaching import editor as E
from study.session.teaching.kinesthetic import Demonstrations
from study.session.teaching.state import Teaching, new_teaching

#: Channels whose records show teaching activity (time after the last tick counts as teaching).
ACTIVITY_CHANNELS = ("/teach", "/skill", "/robot", "/preview")


@dataclasses.dataclass
class ResumePoint:
    protocol: Protocol
    assignment: Assignment
    simulated: dict | None
    steps: list[Step]
    step_index: int
    last_t_mono: float
    last_t_wall: float
    salvaged: bool
    log_report: str
    preview_count: int = 0
    teaching: Teaching | None = None  # the interrupted teaching phase's state (no demonstration in progress)
    elapsed_s: float = 0.0
    warned: bool = False
    paused: bool = False
    answers: dict = dataclasses.field(default_factory=dict)
    restored: dict = dataclasses.field(default_factory=dict)  # what was restored, for the "interrupted" record

    @property
    def step(self) -> Step:
        return self.steps[self.step_index]


def read_resume_point(folder: Path, participant: str) -> ResumePoint:
    if not segment_paths(folder):
        raise NothingToResume(f"participant {participant} has no session log in {folder}; "
                              "start it without --resume")
    log = read_session(folder)
    msgs = log.messages
    start = next((m for ch, m in msgs if ch == "/session" and m.get("event") == "start"), None)
    if start is None:
        raise NothingToResume(f"{folder}: the log has no session start record (the session was "
                              "interrupted before its first record was saved), so there is nothing to "
                              f"resume. Fix: move the folder aside (e.g. to {folder.name}.unusable) and "
                              f"start the participant again without --resume. ({log.report()})")
    if any(ch == "/phase" and m.get("phase") == "done" for ch, m in msgs):
        raise NothingToResume(f"participant {participant}'s session is already complete")
    protocol = protocol_from_dict(start["protocol"], start.get("protocol_path", ""), start.get("protocol_sha256", ""))
    assignment = Assignment.from_dict(start["assignment"])
    steps = build_steps(protocol, assignment.order)
    exited = {(m.get("phase"), m.get("position")) for ch, m in msgs if ch == "/phase" and m.get("event") == "exit"}
    index = next(i for i, s in enumerate(steps) if (s.phase, s.position) not in exited)

    def last(key: str) -> float:
        return max((float(m[key]) for _, m in msgs if isinstance(m.get(key), (int, float))), default=0.0)

    point = ResumePoint(protocol, assignment, start.get("simulated") or None, steps, index, last("t_mono"),
                        last("t_wall"), log.salvaged, log.report(),
                        preview_count=max((int(m["request_id"]) for ch, m in msgs
                                           if ch == "/preview" and isinstance(m.get("request_id"), int)), default=0))
    step = point.step
    if step.phase == "teaching":
        _restore_teaching(point, participant, msgs)
    elif step.phase in ("survey", "final_survey"):
        qids = {q.id for _, q in questions_for(protocol, step)}
        for ch, m in msgs:
            if ch == "/survey" and m.get("condition") == step.condition and m.get("question_id") in qids:
                point.answers[m["question_id"]] = m.get("answer")
        point.restored["answers_kept"] = sorted(point.answers)
    return point


def _restore_teaching(point: ResumePoint, participant: str, msgs: list) -> None:
    step, c = point.step, point.step.condition
    t = _replay_teaching(step, new_teaching(participant, step, mode_of(point.protocol, step)), msgs)
    ticks = [m for ch, m in msgs if ch == "/timer" and m.get("condition") == c]
    elapsed = max((float(m.get("elapsed_s", 0.0)) for m in ticks), default=0.0)
    paused = bool(ticks) and ticks[-1].get("event") == "paused"
    if ticks and not paused:  # activity after the last tick counts as teaching time
        t_last_tick = float(ticks[-1]["t_mono"])
        after = [float(m["t_mono"]) for ch, m in msgs
                 if m.get("condition") == c and ch.startswith(ACTIVITY_CHANNELS) and float(m["t_mono"]) > t_last_tick]
        if after:
            elapsed += max(after) - t_last_tick
    point.elapsed_s = min(elapsed, point.protocol.teaching_limit_s)
    point.warned = any(m.get("event") == "warning" for m in ticks)
    point.paused = paused
    point.restored.update(teaching_time_s=point.elapsed_s, paused=paused, demonstrations=len(t.demos.done),
                          demonstration_in_progress_lost=t.demos.current is not None,
                          skill_hash=t.skill.content_hash(), editor_open=t.editor_open)
    t.demos = dataclasses.replace(t.demos, current=None)
    point.teaching = t


def _replay_teaching(step: Step, t: Teaching, msgs: list) -> Teaching:
    """The teaching state at the end of the log, from the phase's kinesthetic, editor and skill records."""
    demos = t.demos
    started = undoing = False
    current: list | None = None
    done = list(demos.done)
    counter, hand = demos.counter, demos.hand
    for ch, m in msgs:
        if ch == "/phase" and m.get("phase") == "teaching" and m.get("position") == step.position \
                and m.get("event") == "enter":
            started = True
        if not started or m.get("condition") != step.condition or m.get("phase", "teaching") != "teaching":
            continue
        if ch == "/teach/kinesthetic":
            ev = m.get("event")
            if ev == "demonstration_started":
                current = []
            elif ev == "keyframe_recorded" and isinstance(m.get("keyframe"), dict):
                current = [] if current is None else current
                current.append(m["keyframe"])
            elif ev == "demonstration_ended" and current is not None:
                if current:
                    done.append(tuple(current))
                current = None
            elif ev == "demonstration_discarded":
                current = None
            elif ev == "hand" and m.get("hand") in ("open", "closed"):
                hand = m["hand"]
            if isinstance(m.get("demonstration"), int):
                counter = max(counter, m["demonstration"] + 1)
        elif ch == "/teach/gui" and m.get("event") == "undo":
            undoing = True
        elif ch == "/skill" and isinstance(m.get("skill"), dict):
            try:
                sk = Skill.from_dict(m["skill"], "log")
            except Exception:
                continue
            _apply_snapshot(t, sk, m.get("reason"), undoing)
            undoing = False
    t.demos = Demonstrations(tuple(done), tuple(current) if current is not None else None, counter, hand)
    return t


def _apply_snapshot(t: Teaching, skill: Skill, reason: Any, undoing: bool) -> None:
    if reason == "pre_edit":
        t.pre_edit, t.editor = skill, E.Editor(skill)
    elif reason == "edit":
        t.editor = E.restored(t.editor or E.Editor(t.learned), skill, "edit", undoing)
    elif t.editor is not None:
        t.editor = E.restored(t.editor, skill, str(reason), False)
    else:
        t.learned = skill
