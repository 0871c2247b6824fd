"""What a front end shows: the runner's state as one frozen `View` (copies, so nothing leaks back).

`View` is typed (attributes: `v.phase`, `v.editing`) and is still read as the dict it used to
be (`v["phase"]`, `v.get("skill")`, `dict(v)`: a read-only Mapping), so readers move to
attributes one at a time.

Keys (C1: keys may be added, never removed or renamed): participant, phase, condition, mode,
position, task, order, instructions, elapsed_s, remaining_s, limit_s, warned, locked, paused,
skill, selected, editor_open, can_undo, demonstrations, demonstration_keyframes,
current_demonstration, hand, questions, answers, preview_pending, done, feedback, condition_name,
feedback_result, feedback_pending, objects, objects_version, selected_orientation, and the mode's
capabilities (study.session.modes): demonstrates, edits, can_demonstrate, editing, can_open_editor.
Front ends decide what to show from the capabilities, never by comparing mode names.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any

from study.session import modes
from study.session.ports import SessionState
from study.session.steps import questions_for


@dataclasses.dataclass(frozen=True, eq=False)
class View(Mapping):
    """The view's keys and types (C1: keys may be added, never removed or renamed); a read-only
    Mapping of them too (equal to a dict of the same items)."""

    participant: str
    phase: str  # introduction | before_survey | practice | teaching | survey | final_survey | done
    condition: str | None
    mode: str | None  # the condition's mode (study.session.modes): shown, not compared
    position: int | None
    task: str | None
    order: list[str]
    instructions: str
    elapsed_s: float  # teaching time spent (0 outside teaching)
    remaining_s: float | None
    limit_s: float | None  # the protocol's teaching limit (teaching only)
    warned: bool
    locked: bool
    paused: bool
    skill: dict | None  # Skill.to_dict()
    selected: int | None
    # which of the selected c-keyframe's orientations the rings and typed roll/pitch/yaw turn (0-based; 0
    # with none selected)
    selected_orientation: int
    editor_open: bool
    can_undo: bool
    demonstrations: int
    demonstration_keyframes: list[list[dict]]
    current_demonstration: list[dict] | None
    hand: str | None
    questions: list[dict]
    answers: dict[str, Any]
    preview_pending: bool
    done: bool
    feedback: str  # the condition's feedback option: "none" | "robustness"
    condition_name: str | None  # the condition's name in the protocol (shown to participants, not the id)
    # live feedback (study.session.feedback), None / False unless the condition has feedback = "robustness":
    # {n_ok, n_total, n_planned, worst_keyframe (numbered from 1), worst_count, reason, message,
    #  failing (practice-scene names), skill_hash, request_id, current (of the skill as it is now), pending}
    feedback_result: dict | None
    feedback_pending: bool
    # the task's physical objects while practising or teaching (study.session.world): body name ->
    # {pos, quat (w-x-y-z)} as last logged, and a number that changes whenever they do
    objects: dict[str, dict]
    objects_version: int
    # the mode's capabilities (study.session.modes.base.TeachingMode.capabilities): what the mode
    # offers, and, while practising or teaching, what the participant can do now
    demonstrates: bool  # the mode takes kinesthetic demonstrations
    edits: bool  # the mode has the c-keyframe editor
    can_demonstrate: bool  # demonstrations are taken now (K; K-GUI before its editor opens)
    editing: bool  # the editor is open now (G; K-GUI once opened): editor events and box clicks
    can_open_editor: bool  # the participant may open the editor on the learned skill (K-GUI)

    def __getitem__(self, key: str) -> Any:
        if key not in _KEY_SET:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(_KEYS)

    def __len__(self) -> int:
        return len(_KEYS)

    def __repr__(self) -> str:
        return f"View({dict(self)!r})"

    def to_dict(self) -> dict[str, Any]:
        """The view as a plain dict (the same items)."""
        return dict(self)


#: the view's keys, in the order of its fields
_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(View))
_KEY_SET = frozenset(_KEYS)


def _kf_copy(k: dict) -> dict:
    return {"position": list(k.get("position") or []), "orientation": list(k.get("orientation") or []),
            "hand": k.get("hand")}


def _question(runner: SessionState, instrument: str, q) -> dict:
    """A survey question for a front end; a choice among conditions also gets `choice_labels`
    (condition id -> name), so the page shows "Kinesthetic", not "K"."""
    d = {"instrument": instrument, **q.to_dict()}
    if q.kind == "choice":
        names = {c.id: c.name for c in runner.protocol.conditions}
        d["choice_labels"] = {c: names.get(c, c) for c in q.choices}
    return d


def instructions(runner: SessionState) -> str:
    """The participant's text for the runner's current step: the introduction, the practice's or the
    task's description with the condition's instructions, a survey prompt, or the closing words."""
    s, p = runner.step, runner.protocol
    if s.phase == "introduction":
        return p.introduction
    if s.phase == "practice":
        return f"{p.practice_description}\n\n{p.practice_instructions.get(runner.mode(), '')}".strip()
    if s.phase == "teaching":
        c = p.condition(s.condition)
        return f"{p.task_descriptions.get(s.task, s.task)}\n\n{c.instructions}".strip()
    if s.phase in ("before_survey", "survey", "final_survey"):
        return "Please answer the questions."
    return "Thank you: the session is complete."


def build_view(runner: SessionState) -> View:
    """The runner's state as the View front ends draw (Runner.view()): phase, condition, mode, task, skill,
    editor, timer, previews, survey questions, live feedback, the mode's capabilities."""
    s, t, timer = runner.step, runner.teaching, runner.timer
    teaching = s.phase == "teaching"
    el = runner.elapsed() if teaching else 0.0
    ed = t.editor if t else None
    cond = runner.protocol.condition(s.condition) if s.condition else None
    return View(**{
        "participant": runner.participant, "phase": s.phase, "condition": s.condition, "mode": runner.mode(),
        "position": s.position, "task": s.task, "order": list(runner.assignment.order),
        "instructions": instructions(runner),
        "elapsed_s": el, "remaining_s": max(0.0, timer.limit_s - el) if teaching else None,
        "limit_s": timer.limit_s if teaching else None,
        "warned": timer.warned and teaching, "locked": timer.locked and teaching, "paused": timer.paused and teaching,
        "skill": t.skill.to_dict() if t else None, "selected": ed.selected if ed else None,
        "selected_orientation": ed.orientation if ed and ed.selected is not None else 0,
        "editor_open": t.editor_open if t else False, "can_undo": bool(ed and ed.can_undo),
        "demonstrations": len(t.demos.done) if t else 0,
        "demonstration_keyframes": [[_kf_copy(k) for k in d] for d in t.demos.done] if t else [],
        "current_demonstration": [_kf_copy(k) for k in t.demos.current]
        if t and t.demos.current is not None else None,
        "hand": t.demos.hand if t else None,
        "questions": [_question(runner, inst, q) for inst, q in questions_for(runner.protocol, s)],
        "answers": dict(runner.answers), "preview_pending": runner.previewer.pending is not None,
        "done": runner.done,
        "feedback": getattr(cond, "feedback", "none") if cond else "none",
        "condition_name": cond.name if cond else None,
        "feedback_result": runner.feedback.view(),
        "feedback_pending": runner.feedback.active() and runner.feedback.pending,
        "objects": dict(runner.world.poses), "objects_version": runner.world.version,
        **modes.capabilities(runner.mode(), t),
    })
