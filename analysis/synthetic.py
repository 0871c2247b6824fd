"""Tiny session logs written with the study's own log writer (study.log.SessionWriter, typed records).

For tests of the analysis (and for trying the report without the simulator): each log holds
the channels the analysis reads (`/session`, `/phase`, `/teach/kinesthetic`, `/teach/gui`,
`/skill`, `/survey`) as JSON messages on channels with JSON Schemas. The numbers here are
made up by the caller; nothing in this module is data from the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ckf.skill import CKeyframe, Provenance, Skill
from study.log.records import (GuiRecord, KinestheticRecord, PhaseRecord, Record, SessionRecord, SkillRecord,
                               SurveyRecord)

TASKS = ("platter", "pour", "box")


def toy_skill(task: str, n: int = 2, size: float = 0.05, name: str | None = None,
              offset: float = 0.0) -> Skill:
    """A small valid skill for a task (boxes along x, identity orientation)."""
    kfs = [CKeyframe(center=[0.4 + 0.05 * i + offset, 0.0, 0.2], rotation=[1, 0, 0, 0],
                     half_extents=[size, size, size], orientation=[1, 0, 0, 0],
                     hand="closed" if i < n - 1 else "open") for i in range(n)]
    return Skill(name or f"{task}-skill", task, tuple(kfs), Provenance(kind="learned"))


@dataclass
class ConditionSpec:
    """What happened in one condition of a synthetic session."""

    condition: str
    teaching_time_s: float | None = 120.0
    difficulty: float | None = 3
    n_demonstrations: int = 3
    n_gui_edits: int = 0
    skill: Skill | None | str = "auto"   # "auto": a toy skill; None: no /skill final message
    pre_edit_skill: Skill | None | str = "auto"  # K-GUI only
    locked: bool = False
    comments: str | None = None
    answers: dict = field(default_factory=dict)   # other instruments: {instrument: {question_id: answer}}


@dataclass
class SessionSpec:
    """One made-up participant's session for a synthetic log: id, order, each condition's data, the
    final answers, the tasks and the protocol dict to record (default: the paper's)."""

    participant: str
    order: Sequence[str]
    conditions: list[ConditionSpec] = field(default_factory=list)  # in order; may be fewer than 3
    preference: Any = "KG"
    comments: Any = "ok"
    tasks: Sequence[str] = TASKS
    protocol: dict | None = None     # the protocol dict the log records (default: the paper's)


class _LogWriter:
    """The study's own SessionWriter on a made-up clock: one second (or `dt`) between records."""

    def __init__(self, folder: Path):
        from study.log import SessionWriter

        self.t = 0.0
        self.t0 = 1_700_000_000.0
        # never flushed by the wall clock: an unfinished log loses the same tail on every machine
        self.w = SessionWriter(folder, mono=lambda: self.t, wall=lambda: self.t0 + self.t, chunk_size=4096,
                               background_flush=False, flush_interval=math.inf, epoch=self.t0, simulated=True)
        self.path = self.w.path

    def put(self, record: Record, dt: float = 1.0) -> None:
        self.t += dt
        self.w.write(record)

    def close(self, finish: bool = True) -> None:
        """Finish the segment, or (`finish` False) leave it as a killed process would."""
        if finish:
            self.w.close()
        else:
            self.w.abandon()


def _paper_protocol() -> dict:
    from study.protocol import load_protocol
    return load_protocol().raw


def write_session(folder: str | Path, spec: SessionSpec, finish: bool = True) -> Path:
    """Write `<folder>/<participant>/session.mcap` (and the skill JSON files) for a spec."""
    pdir = Path(folder) / spec.participant
    pdir.mkdir(parents=True, exist_ok=True)
    log = _LogWriter(pdir)
    proto = spec.protocol if spec.protocol is not None else _paper_protocol()
    log.put(SessionRecord.of(event="start", participant=spec.participant, protocol=proto,
                             protocol_path="synthetic.toml",
                             protocol_sha256="0" * 64 if spec.protocol is None else "1" * 64,
                             assignment={"order": list(spec.order), "order_index": 0, "tasks": list(spec.tasks),
                                         "method": "synthetic"},
                             software={"analysis.synthetic": "1"}, simulated=True))
    outside = {"condition": None, "position": None, "task": None}
    log.put(PhaseRecord.of(event="enter", phase="introduction", **outside))
    for c in spec.conditions:
        pos = list(spec.order).index(c.condition) + 1
        task = spec.tasks[pos - 1]
        base = {"condition": c.condition, "position": pos, "task": task}
        log.put(PhaseRecord.of(event="enter", phase="teaching", **base))
        if c.condition in ("K", "KG") or (spec.protocol is not None and c.n_demonstrations):
            for d in range(c.n_demonstrations):
                kin = {"condition": c.condition, "task": task, "demonstration": d}
                log.put(KinestheticRecord.of(event="demonstration_started", **kin))
                for _ in range(2):
                    log.put(KinestheticRecord.of(event="keyframe_recorded", **kin,
                                                 keyframe={"position": [0.4, 0, 0.2], "orientation": [1, 0, 0, 0],
                                                           "hand": "open"}, qpos=[0.0] * 6, hand="open"))
                log.put(KinestheticRecord.of(event="demonstration_ended", **kin))
        skill = toy_skill(task) if isinstance(c.skill, str) else c.skill
        if c.condition == "KG":
            pre = toy_skill(task, size=0.03) if isinstance(c.pre_edit_skill, str) else c.pre_edit_skill
            if pre is not None:
                log.put(SkillRecord.of(reason="pre_edit", **base, skill=pre.to_dict(), skill_hash=pre.content_hash()))
        for i in range(c.n_gui_edits):
            kf = (skill or toy_skill(task)).keyframes[0].to_dict()
            for event in ("selected", "resized"):
                log.put(GuiRecord.of(event=event, condition=c.condition, task=task, index=0, keyframe=kf))
        if skill is not None:
            log.put(SkillRecord.of(reason="final", **base, skill=skill.to_dict(), skill_hash=skill.content_hash()))
            skill.save(pdir / f"{pos}_{c.condition}_{task}.json", overwrite=True)
        timed = {} if c.teaching_time_s is None else {"teaching_time_s": c.teaching_time_s}
        log.put(PhaseRecord.of(event="exit", phase="teaching", **base, locked=c.locked, **timed),
                dt=c.teaching_time_s or 1.0)
        after = ((spec.protocol or {}).get("surveys") or {}).get("after_condition", ["difficulty"])
        if "difficulty" in after:
            log.put(SurveyRecord.of(instrument="difficulty", condition=c.condition, question_id="difficulty",
                                    question="How difficult was it?", answer=c.difficulty))
        for inst, qa in c.answers.items():
            for qid, ans in qa.items():
                log.put(SurveyRecord.of(instrument=inst, condition=c.condition, position=pos, question_id=qid,
                                        question=qid, answer=ans))
        if c.comments is not None:
            log.put(SurveyRecord.of(instrument="comments", condition=c.condition, question_id="condition_comments",
                                    question="Comments?", answer=c.comments))
    if len(spec.conditions) == len(spec.order):
        log.put(PhaseRecord.of(event="enter", phase="final_survey", **outside))
        log.put(SurveyRecord.of(instrument="preference", condition=None, question_id="preference",
                                question="If you had to teach another task to the robot, which mode of teaching "
                                         "would you choose?", answer=spec.preference))
        log.put(SurveyRecord.of(instrument="comments", condition=None, question_id="pros_cons",
                                question="Pros and cons of each mode?", answer=spec.comments))
        log.put(SessionRecord.of(event="end", participant=spec.participant))
    log.close(finish=finish)
    return log.path


ORDERS = (("K", "G", "KG"), ("K", "KG", "G"), ("G", "K", "KG"), ("G", "KG", "K"),
          ("KG", "K", "G"), ("KG", "G", "K"))


def write_study(folder: str | Path, n: int = 6, seed: int = 0) -> list[Path]:
    """n complete synthetic sessions with random (seeded) times, ratings and preferences."""
    import numpy as np
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        order = ORDERS[i % len(ORDERS)]
        conds = []
        for c in order:
            t = float(rng.uniform(60, 400)) + (100 if c == "KG" else 0)
            task = TASKS[order.index(c)]
            conds.append(ConditionSpec(
                condition=c, teaching_time_s=round(t, 1), difficulty=int(rng.integers(1, 8)),
                n_demonstrations=0 if c == "G" else int(rng.integers(2, 5)),
                n_gui_edits=0 if c == "K" else int(rng.integers(1, 4)),
                skill=toy_skill(task, n=2, size=float(rng.uniform(0.01, 0.1)), offset=0.001 * i)))
        pref = ["K", "G", "KG"][int(rng.choice(3, p=[0.3, 0.1, 0.6]))]
        paths.append(write_session(folder, SessionSpec(f"P{i + 1:02d}", order, conds, pref)))
    return paths
