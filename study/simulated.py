"""Simulated participants: scripted teachers driving the real `Runner` with a person's events.

A `Teacher` looks at `runner.view()` and sends the events a person would: it reads the
introduction, practises, teaches in the condition's mode, answers the surveys. Simulated time
advances a `SimClock` (the runner's injected clock) by realistic amounts per action, so a
session takes minutes of session time and milliseconds of wall time.

A teacher tries to do the task: its errors are of size and placement, while the hand state
sequence, the grasp and the tipping are what the task needs most of the time.

- kinesthetic: several demonstrations; each keyframe's position is drawn inside the task's
  natural keyframe `spread` (a careful teacher covers more of it), orientation jittered (a
  pour is tipped on past the natural pose, never short of it: a person tips until it pours);
  sometimes a bad demonstration (a keyframe far off, a wrong hand, a missing keyframe), which a
  careful teacher may discard.
- several ways of holding the hand (issue 27): in a condition whose skill is learned with several
  orientations per c-keyframe (protocol `learn_method = "multi_orientation"`: its instructions
  invite showing each way), a teacher takes the invitation up with probability
  `orientation_variety` (once per condition) and then shows every second demonstration (the
  2nd, 4th, ... it completes) the other way the task allows (`_other_way`): a cup grasped from above (practice, platter: a
  round cup) with the hand turned 90 degrees about the vertical from the grasp to the release,
  the same for every keyframe of the demonstration (a person keeps the grip; the cup's pose does
  not change); a pour tipped to the other side by the same angle (the lip then lies on the other
  side of the hand, still over the bowl: the task check passes the natural skill so turned in
  14 of 15 test scenes). The lid push allows one way. In other conditions a teacher shows one
  way, as the paper's study assumed; the choice draws on its own stream, so every other draw
  (and every simulation without such a condition) is as it was.
- GUI: creates c-keyframes near the natural ones (the one that grasps the cup aimed at it),
  turns the hand where it must turn far from the new box's pointing down (most of the time),
  resizes some (often not enough, as in the paper), moves them, previews a few times and fixes
  the keyframe a preview says failed.
- K-GUI: demonstrations, then the editor: enlarges or moves some learned c-keyframes, sets a
  learned c-keyframe's wrong hand state right (most of the time), previews (with nothing
  learned, it builds the skill in the editor as in GUI teaching). A discarded demonstration is
  given again, as a person would.
- Live feedback (conditions with feedback = "robustness", issue 13): after its GUI or K-GUI
  edits the teacher reads the meter; with probability `feedback_response` per message it acts on
  the c-keyframe the feedback names as failing most (enlarges or moves its box when the arm
  cannot get there, shrinks it when the words say the boxes' poses do not do the task), at most
  `feedback_edits` times, and undoes an edit that lowered the score if it notices (skill). It
  stops when the meter is full, when it chooses to move on, or when the time warning came.
  A model of a teacher, with its own assumptions: nothing in it knows the study's outcome.

`TeacherParams` (skill, resize_care, demonstrations, time_per_action_s, previews, ...) make a
teacher better or worse; `sample_params(rng)` draws a plausible population.

While demonstrating, the teacher guides the arm: the runner receives its joint angles at 30 Hz
during each move (IK on the task's scene), and the keyframe recorded is where the arm really is.
With `physics=True` (`study simulate --physics`) those joints drive the runner's physical world as
a person's do (the cup is grasped, carried, dropped; /world/objects logged); the teacher does not
look at the objects, so its skills are the same either way. A preview is an execution in the
physics either way, and the teacher reads it as a person reads the page: a plan that reaches every
keyframe but does not do the task is a failed preview, and the keyframe it names is fixed.

Survey answers come from what the teacher went through, never from the paper's results: each
action costs effort (`ACTION_EFFORT`; moving boxes in 3D costs more, and more so for a less
skilled teacher), difficulty grows with the effort, failed previews and time pressure of that
teaching run (with crossed tasks a condition has several, each rated on its own), and the
preferred mode is the least difficult one over its runs together, weighed against having seen the
skill work in a preview. A resumed simulated participant remembers only the conditions it
taught after the resume.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from study import runner as R
from study.session.view import View
from study.simulated_answers import SurveyAnswers
from study.simulated_tasks import angle_deg, grasp_keyframe, other_way, task_scene, tipping_keyframes


#: Effort (arbitrary units) one action costs a teacher; spatial GUI actions scale with 1.5 - skill.
#: A GUI move or turn includes the camera work around it; recording a keyframe is a button press
#: with the arm in hand. These weights are the simulator's assumptions, not measurements.
ACTION_EFFORT = {
    "KeyframeRecorded": 0.6, "HandToggled": 0.2, "DemonstrationStarted": 0.2, "DemonstrationEnded": 0.1,
    "DemonstrationDiscarded": 0.4, "GuiCreate": 0.5, "GuiMove": 3.0, "GuiRotate": 3.0, "GuiResize": 1.5,
    "GuiSelect": 0.3, "GuiReorder": 0.5, "GuiDelete": 0.3, "PreviewRequest": 0.2, "OpenEditor": 0.2,
    "FailedPreview": 1.0,
}
SPATIAL_GUI_ACTIONS = ("GuiMove", "GuiRotate", "GuiResize")
#: How often a guided arm's joint angles are logged (the log format asks for at least 30 Hz).
ROBOT_STATE_HZ = 30


class SimClock:
    """A fake monotonic clock the teacher advances."""

    def __init__(self, t: float = 0.0):
        self.t = float(t)

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        """Move the clock on by `dt` seconds (a negative `dt` is taken as 0: time never runs back)."""
        self.t += max(0.0, float(dt))


@dataclasses.dataclass(frozen=True)
class TeacherParams:
    """One simulated teacher's traits: skill and care (0..1), how many demonstrations and previews, the
    mean simulated seconds per action, and how it edits, reacts to feedback and answers the preference."""

    skill: float = 0.7  # 0..1: precision of poses, fewer bad demonstrations
    resize_care: float = 0.4  # 0..1: how often and how far GUI boxes are enlarged to the true spread
    demonstrations: int = 4  # kinesthetic demonstrations (K-GUI uses one fewer)
    time_per_action_s: float = 15.0  # mean simulated seconds per action
    previews: int = 1  # at most this many previews per condition
    bad_demo_rate: float = 0.15  # chance a demonstration has a mistake (scaled by 1 - skill)
    edit_rate: float = 0.6  # K-GUI: share of learned c-keyframes edited
    preference: str | None = None  # final answer; None: the condition this teacher found best (_preferred)
    feedback_response: float = 0.6  # 0..1: chance to act on one live-feedback message (feedback conditions)
    feedback_edits: int = 4  # at most this many edits made in reaction to feedback per condition
    #: chance the teacher shows the task's other way of holding the hand in every second
    #: demonstration (conditions learning several orientations only; see the module docstring)
    orientation_variety: float = 0.6

    def to_dict(self) -> dict:
        """The parameters as a plain dict (logged in the start record's `simulated` field, as `teacher`)."""
        return dataclasses.asdict(self)


def sample_params(rng: np.random.Generator) -> TeacherParams:
    # the feedback parameters come from a child stream, so adding them left every other draw (and
    # hence every simulation of a protocol without feedback) as it was
    """A random teacher from `rng` (the same generator state gives the same teacher)."""
    fb = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
    ways = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])  # (issue 27: the same pattern)
    return TeacherParams(
        feedback_response=float(np.clip(fb.beta(3, 2), 0.0, 1.0)),
        feedback_edits=int(fb.integers(2, 7)),
        orientation_variety=float(ways.uniform(0.3, 0.9)),
        skill=float(np.clip(rng.beta(4, 2), 0.05, 0.98)),
        resize_care=float(np.clip(rng.beta(2, 2.5), 0.0, 1.0)),
        demonstrations=int(rng.integers(2, 7)),
        time_per_action_s=float(rng.uniform(8.0, 30.0)),
        previews=int(rng.integers(0, 3)),
        bad_demo_rate=float(rng.uniform(0.05, 0.35)),
        edit_rate=float(rng.uniform(0.3, 0.9)),
    )


class _Stop(Exception):
    """Teaching ended under the teacher's feet (time locked)."""


class Teacher:
    """A scripted participant: drives a Runner through every phase with events, as the page would, on a
    simulated clock (`wall_delay` adds real seconds per action, for watching it in a browser)."""

    def __init__(self, params: TeacherParams, rng: np.random.Generator, clock: SimClock,
                 preview: bool = True, wall_delay: float = 0.0):
        self.p, self.rng, self.clock = params, rng, clock
        self.preview, self.wall_delay = preview, wall_delay
        self.warned = False
        self.effort = 0.0  # effort spent in the current teaching phase (see _spend)
        #: per teaching run (condition id, position): effort, previews, failures, time pressure. A run's
        #: survey reads its run; the preference a condition's runs together (crossed tasks: several)
        self.experience: dict[tuple, dict] = {}
        self.answers = SurveyAnswers(params, rng, self.experience)
        self.q: np.ndarray | None = None  # the arm's joint angles while guiding it
        # the other way of holding the hand (issue 27) draws on its own stream
        self.ways_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
        self.takes_ways: dict[str, bool] = {}  # per condition id: shows the other way (see _shows_other_way)

    # -- helpers --------------------------------------------------------------------------------
    def _wait(self, runner: R.Runner, mean_s: float) -> None:
        dt = float(self.rng.lognormal(np.log(max(mean_s, 0.5)), 0.35))
        self.clock.advance(dt)
        if self.wall_delay:
            time.sleep(self.wall_delay)
        for n in runner.tick():
            if n.kind == "warning":
                self.warned = True

    def _act(self, runner: R.Runner, event: Any, think: float | None = None, phase: str | None = None) -> list:
        """Spend time, then send the event; stop if the phase changed under us (10-min lock)."""
        phase = phase or runner.phase
        self._wait(runner, self.p.time_per_action_s if think is None else think)
        if runner.phase != phase:
            raise _Stop
        notices = runner.handle(event)
        if phase == "teaching":
            self._spend(event)
        for n in notices:
            if n.kind == "warning":
                self.warned = True
        if runner.phase != phase and not isinstance(event, R.Next):
            raise _Stop
        return notices

    # -- effort: what the surveys are answered from (study.simulated_answers) --------------------
    def _spend(self, event: Any) -> None:
        """Add the effort an action costs this teacher. Placing, turning and sizing a box in 3D with
        a mouse costs more than pressing Record with the arm in hand, and more so for a less
        skilled teacher (the paper, Sec. VI.B: users struggled most with moving keyframes in 3D)."""
        cost = ACTION_EFFORT.get(type(event).__name__, 0.0)
        if type(event).__name__ in SPATIAL_GUI_ACTIONS:
            cost *= 1.5 - self.p.skill
        self.effort += cost

    def _natural(self, task: str):
        from ckf.tasks import get_task
        return get_task(task).natural_keyframes

    def _tip_further(self, before, q, deg: float):
        """The orientation q reached by turning from `before` (tipping a held cup), turned on
        by |N(0, deg)| degrees about the same axis, then jittered a third as much: the teacher
        overshoots rather than stops short."""
        r0 = Rotation.from_quat(np.asarray(before, float), scalar_first=True)
        r1 = Rotation.from_quat(np.asarray(q, float), scalar_first=True)
        tip = (r1 * r0.inv()).as_rotvec()
        axis = tip / (np.linalg.norm(tip) or 1.0)
        more = Rotation.from_rotvec(axis * np.radians(abs(self.rng.normal(0, deg))))
        return self._jitter_quat((more * r1).as_quat(scalar_first=True), deg / 3)

    def _jitter_quat(self, q, deg: float):
        rot = Rotation.from_quat(np.asarray(q, float), scalar_first=True)
        noise = Rotation.from_rotvec(self.rng.normal(0, np.radians(deg), 3))
        return (noise * rot).as_quat(scalar_first=True).tolist()

    # -- the session ------------------------------------------------------------------------------
    def run(self, runner: R.Runner) -> None:
        """Go through the whole session on `runner` (introduction, practice, teaching, surveys) until it is done."""
        while not runner.done:
            v = runner.view()
            phase = v.phase
            if phase == "introduction":
                self._wait(runner, 90)
                runner.handle(R.Next())
            elif phase in ("practice", "teaching"):
                self.warned = v.warned
                try:
                    self._teach(runner, v, practice=(phase == "practice"))
                except _Stop:
                    continue
                if runner.phase == phase:
                    self._wait(runner, 5)
                    if runner.phase == phase:
                        runner.handle(R.Next())
            elif phase == "before_survey":  # the protocol's surveys.before (e.g. demographics)
                for q in v.questions:
                    if q["id"] not in v.answers:
                        self._wait(runner, 15)
                        runner.handle(R.SurveyAnswer(q["id"], self.answers.item(q, None)))
                self._wait(runner, 5)
                runner.handle(R.Next())
            elif phase == "survey":
                self.answers.survey(runner, v, self._wait)
            elif phase == "final_survey":
                self.answers.final(runner, v, self._wait)
            else:
                break

    def _teach(self, runner: R.Runner, v: View, practice: bool) -> None:
        if practice:  # a short go at each way the mode teaches, on the practice task
            self._wait(runner, 60)
            if v.demonstrates:
                self._demonstrations(runner, v.task, 1)
            if v.edits:
                self._gui(runner, v.task, budget=1, previews=0)
            return
        exp = self.answers.run((v.condition, v.position))
        self.effort = 0.0
        t0 = self.clock()
        try:
            self._teach_mode(runner, v)
        finally:
            exp["effort"] += self.effort
            exp["minutes"] += (self.clock() - t0) / 60.0
            exp["warned"] = exp["warned"] or self.warned

    def _teach_mode(self, runner: R.Runner, v: View) -> None:
        """Teach as the mode's capabilities allow: demonstrate while demonstrations are taken (one
        fewer when the editor follows), open the editor where the mode opens it on the learned
        skill, then edit: corrections of a learned skill, else build the skill in the editor."""
        if v.can_demonstrate:
            wanted = max(1, self.p.demonstrations - 1) if v.can_open_editor else self.p.demonstrations
            self._demonstrations(runner, v.task, wanted - v.demonstrations)
        if v.can_open_editor:
            self._act(runner, R.OpenEditor(), think=10)
        if not v.edits:
            return
        if v.demonstrates and runner.view().skill["keyframes"]:
            self._kgui_edits(runner, v.task)
        else:  # nothing was learned (no demonstration kept), or no demonstrations: build it in the editor
            self._gui(runner, v.task, budget=None, previews=self.p.previews)

    # -- kinesthetic ------------------------------------------------------------------------------
    def _demonstrations(self, runner: R.Runner, task: str, n: int) -> None:
        """Give `n` completed demonstrations; a discarded one is given again (at most two extra tries)."""
        nks = self._natural(task)
        tips = tipping_keyframes(task)
        cover = 0.4 + 0.6 * self.p.skill  # how much of each spread the teacher explores
        completed = attempts = 0
        while completed < max(0, n) and attempts < max(0, n) + 2:
            attempts += 1
            if self.warned:
                return
            bad = self.rng.random() < self.p.bad_demo_rate * (1.5 - self.p.skill)
            bad_kind = self.rng.choice(["far", "hand", "skip"]) if bad else None
            bad_at = int(self.rng.integers(len(nks)))
            other = self._shows_other_way(runner, task)
            self._act(runner, R.DemonstrationStarted(), think=10)
            self.q = None  # each demonstration starts from the home pose
            hand = runner.view().hand
            for j, nk in enumerate(nks):
                if bad_kind == "skip" and j == bad_at:
                    continue
                pos = np.asarray(nk.position) + self.rng.uniform(-1, 1, 3) * np.asarray(nk.spread) * cover
                pos += self.rng.normal(0, 0.004 * (1.5 - self.p.skill), 3)
                want = nk.hand
                if bad_kind == "far" and j == bad_at:
                    pos += self.rng.normal(0, 0.12, 3)
                if bad_kind == "hand" and j == bad_at:
                    want = "open" if want == "closed" else "closed"
                if want != hand:
                    self._act(runner, R.HandToggled(hand=want), think=4)
                    hand = want
                shown, before = other.get(j, (nk.orientation, nks[j - 1].orientation if j else None))
                if j in tips:   # tipping the held cup: a person tips it until it pours, not short of that
                    quat = self._tip_further(before, shown, 12 * (1.2 - self.p.skill))
                else:
                    quat = self._jitter_quat(shown, 12 * (1.2 - self.p.skill))
                pos, quat, q = self._guide_arm(runner, task, pos, quat)
                self._act(runner, R.KeyframeRecorded(pos, quat, qpos=q), think=1.0)
            if bad and self.rng.random() < self.p.skill:  # noticed the mistake
                self._act(runner, R.DemonstrationDiscarded(), think=6)
            else:
                self._act(runner, R.DemonstrationEnded(), think=6)
                completed += 1

    def _shows_other_way(self, runner: R.Runner, task: str) -> dict:
        """This demonstration's other way of holding the hand ({}: the natural way): only in a
        condition that learns several orientations, by a teacher who takes the invitation up
        (probability orientation_variety, once per condition), every second demonstration."""
        cid = runner.step.condition
        try:
            method = runner.protocol.condition(cid).learn_method if cid else "paper"
        except KeyError:
            method = "paper"
        if method != "multi_orientation":
            return {}
        ways = other_way(task)
        if not ways:
            return {}
        if cid not in self.takes_ways:
            self.takes_ways[cid] = bool(self.ways_rng.random() < self.p.orientation_variety)
        return ways if self.takes_ways[cid] and runner.view().demonstrations % 2 == 1 else {}

    def _guide_arm(self, runner: R.Runner, task: str, pos: np.ndarray, quat: list[float]):
        """Move the arm by hand to the pose, as a person does before pressing Record.

        The runner gets the arm's joint angles at 30 Hz during the move (`RobotState`), and the
        keyframe recorded is where the arm really is: a guided arm can only be where it can be,
        so an unreachable intended pose becomes the nearest pose IK finds."""
        phase = runner.phase
        scene = task_scene(task)
        start = np.asarray(scene.home_qpos if self.q is None else self.q, float)
        ik = scene.kin.ik(np.asarray(pos, float), np.asarray(quat, float), start)
        goal = scene.kin.wrap(ik.qpos)
        reached_pos, reached_quat = scene.tool_pose(goal)
        self._wait(runner, max(1.0, self.p.time_per_action_s - 2.0))
        if runner.phase != phase:
            raise _Stop
        move_s = float(np.clip(np.linalg.norm(goal - start) / 0.6, 1.0, 4.0))
        steps = int(move_s * ROBOT_STATE_HZ)
        hand = runner.view().hand
        for i in range(1, steps + 1):
            self.clock.advance(1.0 / ROBOT_STATE_HZ)
            q = start + (goal - start) * (i / steps)
            try:
                runner.handle(R.RobotState(q.tolist(), hand=hand))
            except R.EventRejected:
                if runner.phase != phase:  # the time limit locked teaching mid-move
                    raise _Stop from None
                raise
        runner.tick()
        if runner.phase != phase:
            raise _Stop
        self.q = goal
        return ([float(x) for x in reached_pos], [float(x) for x in reached_quat], goal.tolist())

    # -- GUI --------------------------------------------------------------------------------------
    def _resize_target(self, nk) -> list[float] | None:
        """New half-extents, or None to keep the box as it is (often, as in the paper)."""
        if self.rng.random() > self.p.resize_care:
            return None
        frac = self.rng.uniform(0.3, 1.0) * (0.5 + 0.5 * self.p.resize_care)
        size = np.maximum(np.asarray(nk.spread) * frac, R.DEFAULT_HALF_EXTENT)
        if np.allclose(size, R.DEFAULT_HALF_EXTENT):  # the default box already covers it
            return None
        return size.tolist()

    def _gui(self, runner: R.Runner, task: str, budget: int | None, previews: int) -> None:
        nks = self._natural(task)
        grasp_at = grasp_keyframe(task)
        existing = len(runner.view().skill["keyframes"])
        for j, nk in enumerate(nks[:budget] if budget else nks):
            if j < existing:
                continue
            if self.warned:
                break
            self._act(runner, R.GuiCreate(), think=self.p.time_per_action_s * 0.7)
            # a teacher trying to do the task aims the box that picks the object up at it (the
            # fingers around the cup are easy to see), the others only roughly
            aim = 0.004 if j == grasp_at else 0.015
            center = np.asarray(nk.position) + self.rng.normal(0, aim * (1.5 - self.p.skill), 3)
            self._act(runner, R.GuiMove(center.tolist()), think=self.p.time_per_action_s * 1.5)
            # a hand that must turn far from the new box's default (pointing down: grasping a cup
            # from the side, tipping it, pushing a lid) is turned most of the time; a small
            # difference is often left as it is
            turn = 0.85 + 0.15 * self.p.skill if angle_deg(nk.orientation, R.DOWN) > 30 else 0.5 + 0.5 * self.p.skill
            if nk.orientation is not None and self.rng.random() < turn:
                self._act(runner, R.GuiRotate(orientation=self._jitter_quat(nk.orientation, 8 * (1.2 - self.p.skill))))
            if nk.hand != "open":
                self._act(runner, R.HandToggled(hand=nk.hand), think=4)
            size = self._resize_target(nk)
            if size is not None:
                self._act(runner, R.GuiResize(size), think=self.p.time_per_action_s * 1.2)
        if budget is None:
            self._respond_to_feedback(runner, task)
        self._previews(runner, task, previews)

    def _previews(self, runner: R.Runner, task: str, previews: int) -> None:
        if not self.preview:
            return
        from ckf.planning import Plan  # (the runner's previews import it anyway)

        nks = self._natural(task)
        for _ in range(previews):
            if self.warned or not runner.view().skill["keyframes"]:
                return
            notices = self._act(runner, R.PreviewRequest(), think=8)
            runner.wait_preview()
            result = next((n.data for n in notices if n.kind == "preview_result"), None)
            self._wait(runner, 25)  # watching the robot move
            planned = (result or {}).get("plan")
            plan = Plan.from_dict(planned) if planned else None  # no plan (an error): not a failed one
            # what the page shows: a plan that reaches every keyframe but whose execution in the
            # physics does not do the task is a failed preview too (its keyframe is the one to fix)
            ex = (result or {}).get("execution")
            done = (plan is None or plan.success) and (not isinstance(ex, dict) or bool(ex.get("done", True)))
            if runner.phase == "teaching":
                view = runner.view()
                exp = self.answers.run((view.condition, view.position))
                exp["previews"] += 1
                exp["failed_previews"] += not done
                self.effort += 0.0 if done else ACTION_EFFORT["FailedPreview"]
            if done or self.rng.random() > self.p.skill:
                return
            failed = next((k.index for k in (plan.keyframes if plan is not None else []) if not k.success),
                          ex.get("keyframe") if isinstance(ex, dict) else None)
            n_kf = len(runner.view().skill["keyframes"])
            if failed is None or failed >= n_kf:
                return
            target = nks[min(failed, len(nks) - 1)]
            self._act(runner, R.GuiSelect(failed), think=5)
            self._act(runner, R.GuiMove((np.asarray(target.position) + self.rng.normal(0, 0.005, 3)).tolist()))

    def _kgui_edits(self, runner: R.Runner, task: str) -> None:
        nks = self._natural(task)
        kfs = runner.view().skill["keyframes"]
        for i, kf in enumerate(kfs):
            if self.warned:
                break
            if self.rng.random() > self.p.edit_rate:
                continue
            nk = min(nks, key=lambda n: float(np.linalg.norm(np.asarray(n.position) - kf["center"])))
            self._act(runner, R.GuiSelect(i), think=6)
            if self.rng.random() < 0.5:
                size = self._resize_target(nk)
                if size is not None:
                    size = np.maximum(size, kf["half_extents"]).tolist()  # editing enlarges
                    self._act(runner, R.GuiResize(size), think=self.p.time_per_action_s * 1.2)
            else:
                center = np.asarray(kf["center"]) * 0.5 + np.asarray(nk.position) * 0.5
                self._act(runner, R.GuiMove(center.tolist()), think=self.p.time_per_action_s * 1.5)
        self._fix_hands(runner, task)
        self._respond_to_feedback(runner, task)
        self._previews(runner, task, self.p.previews)

    def _fix_hands(self, runner: R.Runner, task: str) -> None:
        """K-GUI: the teacher reads each learned c-keyframe's hand state (a toggle on the page)
        and sets the one the task needs where it is wrong (the hand of the natural keyframe
        nearest it), most of the time: a learned skill whose hand never opens to release the
        cup, or never closes on it, is what a person trying to do the task corrects."""
        nks = self._natural(task)
        for i, kf in enumerate(runner.view().skill["keyframes"]):
            if self.warned:
                return
            nk = min(nks, key=lambda n: float(np.linalg.norm(np.asarray(n.position) - kf["center"])))
            if kf["hand"] != nk.hand and self.rng.random() < 0.6 + 0.4 * self.p.skill:
                self._act(runner, R.GuiSelect(i), think=6)
                self._act(runner, R.HandToggled(hand=nk.hand, index=i), think=4)

    # -- live feedback ----------------------------------------------------------------------------
    def _respond_to_feedback(self, runner: R.Runner, task: str) -> None:
        """Read the practice-scene meter and act on the c-keyframe it names (see the module docstring)."""
        v = runner.view()
        if v.feedback != "robustness" or v.phase != "teaching":
            return
        exp = self.answers.run((v.condition, v.position))
        nks = self._natural(task)
        for _ in range(max(0, self.p.feedback_edits)):
            fb = runner.view().feedback_result
            if fb is None or self.warned:
                return
            self._wait(runner, 5)  # reading the message
            exp["feedback_read"] = exp.get("feedback_read", 0) + 1
            kfs = runner.view().skill["keyframes"]
            k = (fb["worst_keyframe"] or 0) - 1
            if fb["n_ok"] >= fb["n_total"] or not 0 <= k < len(kfs) or self.rng.random() > self.p.feedback_response:
                return  # all scenes work, nothing to point at, or the teacher moves on
            kf = kfs[k]
            nk = min(nks, key=lambda n: float(np.linalg.norm(np.asarray(n.position) - kf["center"])))
            half = np.asarray(kf["half_extents"], float)
            reason = fb["reason"]
            self._act(runner, R.GuiSelect(k), think=5)
            blocked = "obstacle" in reason or "path" in reason  # the arm cannot get into the box
            if "do the task" in reason:  # the boxes hold poses that fail the task: make the box smaller
                event = R.GuiResize(np.maximum(half * self.rng.uniform(0.5, 0.8), 0.005).tolist())
            elif not blocked or self.rng.random() < 0.3:  # out of reach, or the motion misses: move it
                center = np.asarray(kf["center"]) + (np.asarray(nk.position) - kf["center"]) * self.rng.uniform(0.3, 0.8)
                event = R.GuiMove((center + self.rng.normal(0, 0.01 * (1.5 - self.p.skill), 3)).tolist())
            else:  # cannot get there without touching an obstacle / no path: give the arm more room
                grow = self.rng.uniform(1.3, 2.2) * (0.7 + 0.6 * self.p.resize_care)
                event = R.GuiResize(np.clip(half * grow, R.DEFAULT_HALF_EXTENT, 0.2).tolist())
            think = self.p.time_per_action_s * (1.2 if isinstance(event, R.GuiResize) else 1.5)
            self._act(runner, event, think=think)
            exp["feedback_edits"] = exp.get("feedback_edits", 0) + 1
            after = runner.view().feedback_result
            if after is not None and after["n_ok"] < fb["n_ok"] and self.rng.random() < self.p.skill:
                self._act(runner, R.GuiUndo(), think=4)  # that made it worse: take it back

    # -- surveys ----------------------------------------------------------------------------------


def participant_ids(n: int) -> list[str]:
    """The simulated participants' ids S01, S02, ... for n of them."""
    return [f"S{i + 1:02d}" for i in range(n)]


def simulate_participant(pid: str, index: int, out: str, seed: int, *, protocol=None, resume: bool = False,
                         preview: bool = True, wall_delay: float = 0.0,
                         params: TeacherParams | None = None, physics: bool = False,
                         assignment=None) -> R.Runner:
    """Run (or resume) one simulated participant to the end; returns the closed runner.

    `physics`: the runner's live physical world moves the task's objects while the teacher
    demonstrates, as in a person's session (`study.session.world`; /world/objects logged). Off by
    default: the teacher does not look at the objects (its keyframes and skills are the same
    either way), and the physics costs ~4x a participant's CPU today (benchmarks/README.md).
    Previews are executions in the physics either way. `assignment`: the level and order decided
    beforehand (`study.schedule.assign_in_turn`; a new session only), else the runner
    counterbalances against the sessions in `out` now."""
    rng = np.random.default_rng([seed, index])
    params = params or sample_params(rng)
    clock = SimClock()
    runner = R.Runner(protocol, pid, out, resume=resume, clock=clock, preview="sync" if preview else "off",
                      feedback_mode="sync",  # live feedback inline: deterministic on the simulated clock
                      physics=physics, simulated={"teacher": params.to_dict(), "seed": seed, "index": index},
                      assignment=None if resume else assignment)
    if resume:
        # the same teacher as before the interruption (the log has its parameters and seed), whatever
        # --seed this run was given; a fresh stream, so the resumed part does not replay the first one
        logged = runner.simulated if isinstance(runner.simulated, dict) else {}
        if isinstance(logged.get("teacher"), dict):
            known = {f.name for f in dataclasses.fields(TeacherParams)}
            params = TeacherParams(**{k: v for k, v in logged["teacher"].items() if k in known})
        seed = int(logged.get("seed", seed))
        index = int(logged.get("index", index))
        rng = np.random.default_rng([seed, index, runner.segment])
    teacher = Teacher(params, rng, clock, preview=preview, wall_delay=wall_delay)
    try:
        teacher.run(runner)
    finally:
        runner.close()
    return runner
