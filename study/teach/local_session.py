"""A stand-in for the study runner: the teaching state of one condition and its MCAP log.

Used when `study.runner` is not available (plugin tests, `study session` without a runner) and
as the reference for what the bridge expects of a session. It implements the part of the
session state machine the teaching front end drives: one condition at a time (`K`, `G`, `KG`)
on one task, the 10-minute teaching timer with its 9-minute warning, pauses, notes, and the
survey answers; it writes every action to `session.mcap` in the channels of
docs/log-format.md. Phase order and counterbalancing belong to the real runner.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ckf.skill import CKeyframe, Provenance, Skill

WARNING_S = 9 * 60.0
LOCK_S = 10 * 60.0
#: A new c-keyframe: 10 cm cube in front of the robot, hand pointing down.
DEFAULT_CENTER = (0.45, 0.0, 0.15)
DEFAULT_HALF = (0.05, 0.05, 0.05)
DOWN = (0.0, 1.0, 0.0, 0.0)


class McapLog:
    """JSON messages on one channel per kind, with the JSON Schemas of study.log_schemas."""

    def __init__(self, path: Path):
        from mcap.writer import CompressionType, Writer

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = open(path, "wb")
        self._writer = Writer(self._file, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="ckf-study teach")
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._last_flush = time.monotonic()

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            try:
                from study.log_schemas import schema_bytes
                data = schema_bytes(topic)
            except Exception:  # noqa: BLE001 - unknown channel: a permissive schema
                data = json.dumps({"type": "object"}).encode()
            sid = self._writer.register_schema(name=topic.strip("/").replace("/", "."),
                                               encoding="jsonschema", data=data)
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json",
                                                                  schema_id=sid)
        return self._channels[topic]

    def write(self, topic: str, message: dict[str, Any]) -> None:
        with self._lock:
            if self._file.closed:
                return
            t = int(message["t_wall"] * 1e9)
            self._writer.add_message(self._channel(topic), log_time=t, publish_time=t,
                                     data=json.dumps(message).encode())
            now = time.monotonic()
            if now - self._last_flush > 1.0:
                self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        with self._lock:
            if not self._file.closed:
                self._writer.finish()
                self._file.close()


class LocalSession:
    """Teaching state + log for one participant; every mutation is logged before it returns."""

    def __init__(self, participant: str, out_dir: str | Path, *, condition: str = "G",
                 task: str = "practice", position: int | None = 1, clock: Callable[[], float] = time.monotonic,
                 protocol: dict | None = None):
        self.participant = participant
        self.out_dir = Path(out_dir)
        self.clock = clock
        self._t0 = clock()
        self.log = McapLog(self.out_dir / "session.mcap")
        self.lock = threading.RLock()
        self.condition = condition
        self.task = task
        self.position = position
        self.phase = "teaching"
        self.demonstrations: list[list[dict]] = []
        self.demo_qpos: list[list[list[float]]] = []
        self.demo_open = False
        self.hand = "open"
        self.keyframes: list[CKeyframe] = []
        self.selected = -1
        self.preview: dict | None = None
        self.skill_provenance = Provenance(kind="created", source="gui")
        self.teaching_elapsed = 0.0
        self._teach_started: float | None = None
        self.paused = False
        self.warned = False
        self.locked = False
        self._last_tick = -1e9
        self.notes: list[str] = []
        self.survey_questions: list[dict] = []
        self.survey_answers: dict[str, Any] = {}
        self._kg_editing = False
        self._preview_thread = None
        self._new_plan: dict | None = None
        self._emit("/session", event="start", participant=participant, protocol=protocol,
                   protocol_path=None, protocol_sha256=None, assignment=None, software={}, simulated=False)
        self.enter_teaching(condition, task, position)

    # -- plumbing -------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self._t0

    def _emit(self, topic: str, **fields: Any) -> dict:
        msg = {"t_mono": self.now(), "t_wall": time.time(), **fields}
        self.log.write(topic, msg)
        return msg

    def _teach(self, topic: str, **fields: Any) -> dict:
        return self._emit(topic, condition=self.condition, task=self.task, **fields)

    def close(self) -> None:
        with self.lock:
            if self.phase != "done":
                self._emit("/session", event="end", participant=self.participant)
            self.log.close()

    # -- phases and timer -----------------------------------------------------------------
    def enter_teaching(self, condition: str, task: str, position: int | None = None) -> None:
        with self.lock:
            self.condition, self.task, self.position = condition, task, position
            self.phase = "teaching"
            self.demonstrations, self.demo_qpos, self.demo_open = [], [], False
            self.keyframes, self.selected, self.preview = [], -1, None
            self.teaching_elapsed, self._teach_started = 0.0, self.clock()
            self.warned = self.locked = self.paused = False
            self._kg_editing = False
            self.skill_provenance = Provenance(kind="created", source="gui")
            self._emit("/phase", event="enter", phase="teaching", condition=condition, position=position, task=task)

    @property
    def mode(self) -> str:
        """What the teaching panel shows: "kinesthetic", "gui" or "" (not teaching)."""
        if self.phase != "teaching" or self.locked:
            return ""
        if self.condition == "K":
            return "kinesthetic"
        if self.condition == "G":
            return "gui"
        if self.condition == "KG":
            return "gui" if self._kg_editing else "kinesthetic"
        return ""

    def elapsed(self) -> float:
        extra = 0.0 if (self._teach_started is None or self.paused) else self.clock() - self._teach_started
        return self.teaching_elapsed + extra

    def tick(self) -> None:
        """Timers: a tick at least every 5 s, the warning at 9 min, the lock at 10 min."""
        with self.lock:
            if self.phase != "teaching" or self.locked or self.paused:
                return
            e = self.elapsed()
            rem = max(0.0, LOCK_S - e)
            if e - self._last_tick >= 5.0:
                self._last_tick = e
                self._emit("/timer", event="tick", condition=self.condition, elapsed_s=e, remaining_s=rem)
            if e >= WARNING_S and not self.warned:
                self.warned = True
                self._emit("/timer", event="warning", condition=self.condition, elapsed_s=e, remaining_s=rem)
            if e >= LOCK_S:
                self.locked = True
                self._emit("/timer", event="locked", condition=self.condition, elapsed_s=e, remaining_s=0.0)
                self._exit_teaching(locked=True)

    def _exit_teaching(self, locked: bool) -> None:
        self._emit("/skill", reason="final", condition=self.condition, position=self.position, task=self.task,
                   skill=self.skill().to_dict(), skill_hash=self.skill().content_hash())
        self._emit("/phase", event="exit", phase="teaching", condition=self.condition, position=self.position,
                   task=self.task, teaching_time_s=self.elapsed(), locked=locked)
        self.teaching_elapsed = self.elapsed()
        self._teach_started = None
        self.phase = "survey"
        from study.survey import get_instrument
        self.survey_questions = [q.to_dict() | {"instrument": "difficulty"}
                                 for q in get_instrument("difficulty").questions]
        self._emit("/phase", event="enter", phase="survey", condition=self.condition, position=self.position,
                   task=self.task)

    def next(self) -> None:
        with self.lock:
            self._emit("/experimenter", event="next", text="")
            if self.phase == "teaching":
                self._exit_teaching(locked=False)
            elif self.phase == "survey":
                self._emit("/phase", event="exit", phase="survey", condition=self.condition,
                           position=self.position, task=self.task)
                self.phase = "done"
                self._emit("/phase", event="enter", phase="done", condition=None, position=None, task=None)
                self._emit("/session", event="end", participant=self.participant)

    def pause(self) -> None:
        with self.lock:
            if self.paused:
                return
            self.teaching_elapsed = self.elapsed()
            self.paused = True
            self._emit("/experimenter", event="pause", text="")
            self._emit("/timer", event="paused", condition=self.condition, elapsed_s=self.teaching_elapsed,
                       remaining_s=max(0.0, LOCK_S - self.teaching_elapsed))

    def resume(self) -> None:
        with self.lock:
            if not self.paused:
                return
            self.paused = False
            self._teach_started = self.clock()
            self._emit("/experimenter", event="resume", text="")
            self._emit("/timer", event="resumed", condition=self.condition, elapsed_s=self.teaching_elapsed,
                       remaining_s=max(0.0, LOCK_S - self.teaching_elapsed))

    def note(self, text: str) -> None:
        with self.lock:
            self.notes.append(text)
            self._emit("/experimenter", event="note", text=text)

    def survey_answer(self, question_id: str, answer: Any) -> None:
        with self.lock:
            q = next((q for q in self.survey_questions if q["id"] == question_id), None)
            self.survey_answers[question_id] = answer
            self._emit("/survey", instrument=(q or {}).get("instrument", "difficulty"), condition=self.condition,
                       question_id=question_id, question=(q or {}).get("text", ""), answer=answer)

    # -- kinesthetic ----------------------------------------------------------------------
    def _can_teach(self, mode: str) -> bool:
        return self.phase == "teaching" and not self.locked and not self.paused and self.mode == mode

    def demonstration_started(self) -> bool:
        with self.lock:
            if not self._can_teach("kinesthetic"):
                return False
            if self.demo_open:
                self.demonstration_ended()
            self.demonstrations.append([])
            self.demo_qpos.append([])
            self.demo_open = True
            self._teach("/teach/kinesthetic", event="demonstration_started",
                        demonstration=len(self.demonstrations) - 1, hand=self.hand)
            return True

    def keyframe_recorded(self, position, orientation, qpos) -> bool:
        with self.lock:
            if not self._can_teach("kinesthetic"):
                return False
            if not self.demo_open:
                self.demonstration_started()
            kf = {"position": [float(x) for x in position], "orientation": [float(x) for x in orientation],
                  "hand": self.hand}
            self.demonstrations[-1].append(kf)
            self.demo_qpos[-1].append([float(x) for x in qpos])
            self._teach("/teach/kinesthetic", event="keyframe_recorded", demonstration=len(self.demonstrations) - 1,
                        keyframe=kf, qpos=[float(x) for x in qpos], hand=self.hand)
            return True

    def demonstration_ended(self) -> bool:
        with self.lock:
            if not self.demo_open:
                return False
            self.demo_open = False
            self._teach("/teach/kinesthetic", event="demonstration_ended",
                        demonstration=len(self.demonstrations) - 1, hand=self.hand)
            if not self.demonstrations[-1]:
                self.demonstrations.pop()
                self.demo_qpos.pop()
            self._learn()
            return True

    def demonstration_discarded(self) -> bool:
        with self.lock:
            if not self.demonstrations:
                return False
            idx = len(self.demonstrations) - 1
            self.demonstrations.pop()
            self.demo_qpos.pop()
            self.demo_open = False
            self._teach("/teach/kinesthetic", event="demonstration_discarded", demonstration=idx, hand=self.hand)
            self._learn()
            return True

    def hand_toggled(self) -> str:
        with self.lock:
            self.hand = "closed" if self.hand == "open" else "open"
            if self.mode == "kinesthetic":
                self._teach("/teach/kinesthetic", event="hand", hand=self.hand,
                            demonstration=len(self.demonstrations) - 1 if self.demo_open else None)
            return self.hand

    def _learn(self) -> None:
        demos = [d for d in self.demonstrations if d]
        if not demos:
            self.keyframes = []
            return
        from ckf.learn import learn_skill
        try:
            skill = learn_skill(demos, method="paper")
        except Exception as e:  # noqa: BLE001 - too few keyframes etc.: keep going, say why
            self.preview = {"status": "error", "message": f"no skill learned yet: {e}"}
            return
        self.keyframes = list(skill.keyframes)
        self.skill_provenance = skill.provenance
        self._emit("/skill", reason="learned", condition=self.condition, position=self.position, task=self.task,
                   skill=self.skill().to_dict(), skill_hash=self.skill().content_hash())

    def open_in_editor(self) -> bool:
        """K-GUI: the learned skill becomes the GUI editor's; logged as the pre-edit skill."""
        with self.lock:
            if self.condition != "KG" or self._kg_editing:
                return False
            if self.demo_open:
                self.demonstration_ended()
            self._kg_editing = True
            self._emit("/skill", reason="pre_edit", condition=self.condition, position=self.position,
                       task=self.task, skill=self.skill().to_dict(), skill_hash=self.skill().content_hash())
            return True

    # -- GUI ------------------------------------------------------------------------------
    def skill(self) -> Skill:
        return Skill(name=f"{self.participant}_{self.condition}_{self.task}", task=self.task,
                     keyframes=tuple(self.keyframes), provenance=self.skill_provenance)

    def _gui(self, event: str, index: int, **extra: Any) -> None:
        kf = self.keyframes[index].to_dict() if 0 <= index < len(self.keyframes) else None
        self._teach("/teach/gui", event=event, index=index, keyframe=kf, **extra)

    def _edited(self) -> None:
        self.preview = None
        s = self.skill()
        self._emit("/skill", reason="edit", condition=self.condition, position=self.position, task=self.task,
                   skill=s.to_dict(), skill_hash=s.content_hash())

    def gui_created(self, keyframe: CKeyframe | None = None) -> int:
        with self.lock:
            if not self._can_teach("gui"):
                return -1
            if keyframe is None:
                base = self.keyframes[self.selected] if 0 <= self.selected < len(self.keyframes) else None
                center = (np.array(base.center) + [0.0, 0.12, 0.0]) if base is not None else DEFAULT_CENTER
                keyframe = CKeyframe(center=np.array(center, float), rotation=np.array([1.0, 0, 0, 0]),
                                     half_extents=np.array(DEFAULT_HALF), orientation=np.array(DOWN),
                                     hand=self.hand)
            self.keyframes.append(keyframe)
            self.selected = len(self.keyframes) - 1
            self._gui("created", self.selected)
            self._edited()
            return self.selected

    def gui_selected(self, index: int) -> bool:
        with self.lock:
            if not (0 <= index < len(self.keyframes)) or index == self.selected:
                return False
            self.selected = index
            self._gui("selected", index)
            return True

    def gui_changed(self, index: int, event: str, **changes: Any) -> bool:
        """event: "moved" (center), "rotated" (rotation and/or orientation) or "resized" (half_extents)."""
        with self.lock:
            if not self._can_teach("gui") or not (0 <= index < len(self.keyframes)):
                return False
            try:
                new = self.keyframes[index].replace(**{k: np.asarray(v, float) for k, v in changes.items()})
            except ValueError as e:
                self.preview = {"status": "error", "message": str(e)}
                return False
            if new == self.keyframes[index]:
                return False
            self.keyframes[index] = new
            self.selected = index
            self._gui(event, index)
            self._edited()
            return True

    def gui_deleted(self, index: int) -> bool:
        with self.lock:
            if not self._can_teach("gui") or not (0 <= index < len(self.keyframes)):
                return False
            kf = self.keyframes.pop(index).to_dict()
            self._teach("/teach/gui", event="deleted", index=index, keyframe=kf)
            self.selected = min(index, len(self.keyframes) - 1)
            self._edited()
            return True

    def gui_reordered(self, index: int, to_index: int) -> bool:
        with self.lock:
            if (not self._can_teach("gui") or not (0 <= index < len(self.keyframes))
                    or not (0 <= to_index < len(self.keyframes)) or index == to_index):
                return False
            kf = self.keyframes.pop(index)
            self.keyframes.insert(to_index, kf)
            self.selected = to_index
            self._gui("reordered", to_index, to_index=to_index, from_index=index)
            self._edited()
            return True

    def gui_hand_toggled(self, index: int) -> bool:
        with self.lock:
            if not self._can_teach("gui") or not (0 <= index < len(self.keyframes)):
                return False
            k = self.keyframes[index]
            self.keyframes[index] = k.replace(hand="closed" if k.hand == "open" else "open")
            self._gui("hand_toggled", index)
            self._edited()
            return True

    # -- preview --------------------------------------------------------------------------
    def request_preview(self) -> bool:
        """Plan the current skill on a worker thread (`study.teach.preview`); logged request/result."""
        from study.teach import preview

        with self.lock:
            if not self._can_teach("gui") or (self._preview_thread is not None and self._preview_thread.is_alive()):
                return False
            s = self.skill()
            h = s.content_hash()
            self.preview = {"status": "planning", "skill_hash": h}
            self._teach("/preview", event="request", skill_hash=h)

        def done(plan: dict) -> None:
            with self.lock:
                self._teach("/preview", event="result", skill_hash=h, plan=plan)
                self.preview = {"status": "done", "skill_hash": h, "plan": plan}
                self._new_plan = plan

        self._preview_thread = preview.start(s, self.task, done)
        return True

    def take_plan(self) -> dict | None:
        """The newest plan, once (the sim animates it)."""
        with self.lock:
            plan, self._new_plan = self._new_plan, None
            return plan

    def wait_preview(self, timeout: float = 60.0) -> None:
        if self._preview_thread is not None:
            self._preview_thread.join(timeout)

    def robot_state(self, qpos, hand: str) -> None:
        if self.phase == "teaching":
            self._emit("/robot/state", condition=self.condition, qpos=[float(x) for x in qpos], hand=hand)

    # -- what the panels draw -------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        with self.lock:
            e = self.elapsed() if self.phase == "teaching" else self.teaching_elapsed
            preview = None
            if self.preview is not None:
                preview = {k: v for k, v in self.preview.items() if k != "plan"}
                plan = self.preview.get("plan")
                if plan is not None:
                    preview["success"] = plan.get("success")
                    preview["keyframes"] = plan.get("keyframes")
            return {
                "participant": self.participant, "condition": self.condition, "task": self.task,
                "position": self.position, "phase": self.phase, "mode": self.mode,
                "elapsed_s": e, "remaining_s": max(0.0, LOCK_S - e), "warning": self.warned,
                "locked": self.locked, "paused": self.paused,
                "demonstrations": [len(d) for d in self.demonstrations], "demo_open": self.demo_open,
                "recorded": [k["position"] for d in self.demonstrations for k in d],
                "hand": self.hand,
                "keyframes": [k.to_dict() for k in self.keyframes], "selected": self.selected,
                "preview": preview, "notes": len(self.notes),
                "survey": [q for q in self.survey_questions if q["id"] not in self.survey_answers]
                if self.phase == "survey" else [],
            }

    def preview_plan(self) -> dict | None:
        with self.lock:
            return None if self.preview is None else self.preview.get("plan")
