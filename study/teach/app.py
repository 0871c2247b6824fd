"""The browser front end of a session: two viser servers and the loop that keeps them in step
with the runner.

- The participant's page on HOST:PORT (127.0.0.1 by default, never viser's 0.0.0.0): the task's
  world (`world.World`), the skill (`boxes.Boxes`) and, for the one tab in control, the page
  (`page.ParticipantPage`); any further tab is a spectator (`page.SpectatorPage`) until the tab
  in control goes away (reload, close), then the oldest spectator takes over.
- The experimenter's page on its own port, behind a random token (`experimenter.ExperimenterPage`).
- Both servers refuse requests from other sites and hosts and every share-tunnel request
  (`security`); the browser can send nothing but viser's GUI and scene events, no file or path.

`Frontend.step()` (about 30 times a second, `run()`): advances the runner's timers, handles its
notices (warning, lock, preview results), follows the hand gizmo (IK), animates a preview, and
redraws what the runner's view says. The front end keeps no session state of its own: every
action is a runner event (`act`), and what is drawn comes from `runner.view()`.
"""

from __future__ import annotations

import collections
import contextlib
import io
import secrets
import threading
import time
from typing import Any, Callable

import numpy as np

from study import runner as R
from study.session.timer import time_phrase
from study.session.view import View
from study.teach import layout, security
from study.teach.boxes import Boxes
from study.teach.experimenter import ExperimenterPage
from study.teach.handles import remove_all
from study.teach.page import ParticipantPage, SpectatorPage
from study.teach.practice_scene import PracticeScene
from study.teach.preview_motion import PreviewMotion
from study.teach.reasons import preview_outcome, sentence as _sentence
from study.teach.world import World
from study.teach.world_view import TaskObjects

FRAME_S = 1 / 30
#: the 3D view's resolution as a fraction of the screen's pixels (viser's `fixedDpr`), unless the
#: page's URL names its own (`?fixedDpr=1` on a machine with a GPU). In software WebGL (headless
#: chromium, lab PCs without a GPU) the frame time is the pixels': see benchmarks/README.md. viser's
#: own adaptive resolution falls to 0.75 after a few slow seconds and cannot go lower.
RENDER_SCALE = 0.5
#: Notices that end the page loop's wait at once instead of at its next 30 Hz step.
WAKE_ON = frozenset({"feedback_result"})
#: viser's own "Software WebGL rendering detected... check that hardware acceleration is enabled"
#: toast sits over the task until closed: a note for whoever set up the machine, not a participant
PARTICIPANT_PAGE_STYLE = "<style>#webgl-software-rendering{display:none !important}</style>"
MESSAGE_S = 12.0
#: a new box is 8 cm wide: big enough to see and to grab its handles
NEW_HALF_EXTENT = 0.04
#: participant actions after which the runner learns the skill (it is busy for a while)
LEARNING_EVENTS = (R.DemonstrationEnded, R.OpenEditor)


class Frontend:
    """A session's two browser pages (participant, experimenter) kept in step with one Runner.
    `start()` serves them, `run()` steps them ~30 times a second until the session is done, `close()` stops them."""

    def __init__(self, runner: R.Runner, *, host: str = "127.0.0.1", port: int = 0, experimenter_port: int = 0,
                 token: str | None = None, render_scale: float | None = RENDER_SCALE):
        """`render_scale`: the 3D view's resolution (`RENDER_SCALE`; None: viser's adaptive one)."""
        self.runner = runner
        self.render_scale = render_scale
        self.host = host
        self.port, self.experimenter_port = int(port), int(experimenter_port)
        self.token = token or secrets.token_urlsafe(12)
        self.lock = threading.RLock()
        self.notices: collections.deque = collections.deque()
        self.view: View = runner.view()
        self.world: World | None = None
        self.boxes: Boxes | None = None
        self.pages: dict[int, Any] = {}
        self.controller: int | None = None
        self.exp_page: ExperimenterPage | None = None
        self.server = self.exp_server = None
        self.url = self.experimenter_url = ""
        self.animating = False
        self._anim: PreviewMotion | None = None  # the preview being played (arm and objects)
        self.objects: TaskObjects | None = None  # the task's physical objects, drawn where they are
        self._message = ("", "", 0.0)
        self._preview_client = None
        self._closed = False
        self.practice: PracticeScene | None = None  # a failing practice scene shown (live feedback)
        self._notifications: list = []  # the warning's, removed when the phase ends
        self.busy = False  # the last step found the runner busy in another thread (learning)
        self._pending_qpos: tuple[list[float], bool] | None = None  # joints the busy runner has not had
        #: timings for benchmarks/frontend.py (perf_counter seconds)
        self.metrics: dict[str, list] = collections.defaultdict(list)
        #: set by a notice the page should show at once (a live-feedback result arrives from the
        #: evaluator's thread between page steps) and by each participant or experimenter action
        #: (a button's answer is drawn at once, not at the next 30 Hz step: 45 ms less under load)
        self._wake = threading.Event()
        runner.subscribe(self._on_notice)

    def _on_notice(self, n: R.Notice) -> None:
        self.notices.append(n)
        if n.kind in WAKE_ON:
            self._wake.set()

    # -- start / stop --------------------------------------------------------------------------------
    def start(self) -> tuple[str, str]:
        """Serve both pages; returns (participant URL, experimenter URL with the token)."""
        import viser

        for p in (self.port, self.experimenter_port):
            if p:
                security.check_serveable(self.host, p)
        # (viser prints its own box of URLs, without the experimenter's token: ours are printed instead)
        with security.guarded_serve(self.host) as bind, contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=self.host, port=self.port, verbose=False,
                                            label="ckf-study")
            bind(self.server.get_port())
        with security.guarded_serve(self.host, token=self.token) as bind, contextlib.redirect_stdout(io.StringIO()):
            self.exp_server = viser.ViserServer(host=self.host, port=self.experimenter_port, verbose=False,
                                                label="ckf-study: experimenter")
            bind(self.exp_server.get_port())
        # shadows cost most of a frame in software WebGL (headless chromium, many lab PCs)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.configure_environment_map(hdri=None)
        security.set_page_head(self.server.get_port(), PARTICIPANT_PAGE_STYLE + layout.PAGE_HEAD + (
            _render_scale_script(float(self.render_scale)) if self.render_scale is not None else ""))
        security.set_page_head(self.exp_server.get_port(), layout.EXPERIMENTER_HEAD)
        for s in (self.server, self.exp_server):
            security.refuse_share(s)
            s.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large",
                                  brand_color=(40, 90, 200))
        shown = self.host if ":" not in self.host else f"[{self.host}]"
        self.url = f"http://{shown}:{self.server.get_port()}/"
        self.experimenter_url = f"http://{shown}:{self.exp_server.get_port()}/?token={self.token}"
        with self.lock:
            self._set_task(self.view.get("task") or self.runner.protocol.practice_task)
            self.exp_page = ExperimenterPage(self.exp_server, self)
            self._camera_defaults()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.step()
        return self.url, self.experimenter_url

    def close(self) -> None:
        """Stop both servers and the hand guide (idempotent); the runner and its log are left to the caller."""
        if self._closed:
            return
        self._closed = True
        for p in list(self.pages.values()):
            if isinstance(p, ParticipantPage):
                p.hand.stop()
        for s in (self.server, self.exp_server):
            if s is not None:
                port = s.get_port()
                try:
                    s.stop()
                except Exception:
                    pass
                security.forget_port(port)

    def run(self, stop: Callable[[], bool] | None = None, linger: Callable[[], bool] | None = None) -> None:
        """Step until `stop()` is true (or the session is done and `linger()` is false)."""
        next_t = time.monotonic()
        while not (stop is not None and stop()):
            if self.runner.done and (linger is None or not linger()):
                break
            try:
                self.step()
            except Exception:  # a drawing bug must not end the participant's session
                import traceback
                traceback.print_exc()
                time.sleep(0.2)
            next_t += FRAME_S
            if self._wake.wait(max(0.0, next_t - time.monotonic())):
                self._wake.clear()
                next_t = time.monotonic()  # stepped early: the next step a whole frame later
            if time.monotonic() - next_t > 1.0:
                next_t = time.monotonic()

    # -- clients ---------------------------------------------------------------------------------------
    def _on_connect(self, client) -> None:
        with self.lock:
            self._camera(client, "task")
            if self.controller is None:
                self.controller = client.client_id
                self.pages[client.client_id] = ParticipantPage(client, self)
            else:
                self.pages[client.client_id] = SpectatorPage(client, self)
            self.pages[client.client_id].update(self.view)

    def _on_disconnect(self, client) -> None:
        with self.lock:
            page = self.pages.pop(client.client_id, None)
            if client.client_id != self.controller:
                return
            self.controller = None
            if page is not None:
                try:
                    page.hand.remove()
                    page.editor.remove()
                except Exception:
                    pass
            if self.pages:  # the oldest spectator takes over
                cid = min(self.pages)
                old = self.pages[cid]
                old.remove()
                self.controller = cid
                self.pages[cid] = ParticipantPage(old.client, self)
                self.pages[cid].update(self.view)

    def controller_connected(self) -> bool:
        """A participant tab is in control (not just spectators, or no tab at all)."""
        return self.controller is not None

    def controller_page(self) -> ParticipantPage | None:
        """The page of the tab in control, or None."""
        p = self.pages.get(self.controller) if self.controller is not None else None
        return p if isinstance(p, ParticipantPage) else None

    # -- actions (called from viser's callbacks) -----------------------------------------------------
    def act(self, event: Any) -> bool:
        """Send a participant action to the runner; a refusal becomes the page's message."""
        t = time.perf_counter()
        if isinstance(event, LEARNING_EVENTS):  # shown while the runner learns (the page's loop goes on)
            self.say("The robot is learning from your demonstrations...", "info")
        try:
            self.runner.handle(event)
        except R.EventRejected as e:
            self.say(_sentence(str(e)), "error")
            return False
        self.metrics[f"act:{type(event).__name__}"].append(time.perf_counter() - t)
        if not isinstance(event, (R.RobotState, R.GuiSelect)):
            self.say("")
        self.view = self.runner.view()
        if not isinstance(event, R.RobotState):  # a drag's steps have their own thread (HandGuide)
            self._wake.set()
        return True

    def act_experimenter(self, event: Any) -> tuple[bool, str]:
        """Send an experimenter action to the runner: (True, "") or (False, why it was refused)."""
        try:
            self.runner.handle(event)
        except R.EventRejected as e:
            return False, str(e)
        self.view = self.runner.view()
        self._wake.set()
        return True, ""

    def practice_scene_name(self) -> str | None:
        """The practice scene shown by live feedback, or None."""
        return self.practice.name if self.practice is not None else None

    def hide_practice_scene(self) -> None:
        """Take the practice scene of live feedback off the 3D view."""
        if self.practice is not None:
            self.practice.hide()

    def say(self, text: str, kind: str = "info") -> None:
        """Set the participant page's message (`kind` "info", "error", "ok", "preview..."); "" clears it."""
        self._message = (text, kind, time.monotonic())

    def message_for_page(self) -> tuple[str, str, bool]:
        """(text, "error"/"ok"/"info", whether it is about a preview: shown next to Preview)."""
        text, kind, t = self._message
        preview = kind.startswith("preview")
        if text and time.monotonic() - t > MESSAGE_S and not preview:
            return "", "", False
        return text, ("error" if kind == "preview-error" else ("ok" if kind == "preview" else kind)), preview

    def answer(self, qid: str, value) -> bool:
        """Answer a survey question for the participant; False (and the page's message) if refused."""
        return self.act(R.SurveyAnswer(qid, value))

    def condition_name(self, cid: str | None) -> str:
        """The protocol's display name of condition id `cid` (the id itself if unknown; "" for none)."""
        if not cid:
            return ""
        try:
            return self.runner.protocol.condition(cid).name
        except Exception:
            return str(cid)

    def send_qpos(self, qpos, final: bool) -> bool:
        """Move the arm to joint positions `qpos` (a drag step; `final` at its end). While the runner is
        busy learning, the latest joints wait and are sent at the next step; False if refused."""
        hand = self.view.get("hand") or "open"
        q = [float(x) for x in qpos]
        with self.runner.unless_busy() as free:
            if not free:  # the runner is learning: the latest joints go to it when it is free again
                pending = self._pending_qpos
                self._pending_qpos = (q, final or (pending is not None and pending[1]))
                return True
            try:
                self.runner.handle(R.RobotState(q, hand))
            except R.EventRejected:
                return False
        if final:
            self.metrics["drag_end"].append(time.perf_counter())
        return True

    def record_keyframe(self) -> bool:
        """Record the arm's current end-effector pose (and qpos) as a keyframe; False if refused."""
        self.metrics["record_click"].append(time.perf_counter())  # the click's callback began (benchmarks)
        w = self.world
        with self.lock:
            q = w.qpos.copy()
            pos, quat = w.fk(q)
        return self.act(R.KeyframeRecorded(pos.tolist(), quat.tolist(), qpos=q.tolist()))

    def create_keyframe(self, client) -> bool:
        """A new box where the work is: the first at the task's object (the one the hand picks up,
        else the one the goal moves), each further one 10 cm above the selected (or last) box,
        kept inside the task's area; it always used to go where the camera looked, beside the
        object in the lid task."""
        from ckf.tasks import get_task

        center = np.asarray(self.runner.default_keyframe().center, float)
        kfs = (self.view.get("skill") or {}).get("keyframes") or []
        try:
            spec = get_task(self.view.get("task"))
            lo = np.subtract(spec.area_center, spec.area_half_extents)
            hi = np.add(spec.area_center, spec.area_half_extents)
            if kfs:
                sel = self.view.get("selected")
                ref = kfs[sel if sel is not None and 0 <= sel < len(kfs) else -1]
                center = np.asarray(ref["center"], float) + [0.0, 0.0, 0.10]
                if center[2] > hi[2]:  # no room above: beside it, towards the robot's side
                    center = np.asarray(ref["center"], float) + [0.0, 0.10, 0.0]
            else:
                center = np.asarray(task_object(spec), float)
            center = np.clip(center, lo, hi)
            center[2] = max(center[2], 0.06)
        except Exception:
            pass
        return self.act(R.GuiCreate(center=center.tolist(), half_extents=[NEW_HALF_EXTENT] * 3))

    def gui_edit(self, kind: str, index: int, values: dict) -> bool:
        """One drag of the editor's handles = one edit (a face drag needs a resize and its move)."""
        t = time.perf_counter()
        if kind == "move":
            ok = self.act(R.GuiMove(values["center"], index=index))
        elif kind == "rotate":
            ok = self.act(R.GuiRotate(rotation=list(values["rotation"]), orientation=list(values["orientation"]),
                                      index=index))
        elif kind == "orient":  # one of several hand orientations turned by the rings (issue 27)
            ok = self.act(R.GuiRotate(orientation=list(values["orientation"]), index=index,
                                      orientation_index=values["orientation_index"]))
        else:
            fields = getattr(R.GuiResize, "__dataclass_fields__", {})
            if "center" in fields:  # a runner that takes the moved centre with the size: one record
                ok = self.act(R.GuiResize(values["half_extents"], index=index, center=values["center"]))
            else:
                ok = self.act(R.GuiResize(values["half_extents"], index=index))
                kf = ((self.view.get("skill") or {}).get("keyframes") or [])[index] if ok else None
                if ok and kf is not None and np.linalg.norm(np.subtract(kf["center"], values["center"])) > 1e-6:
                    ok = self.act(R.GuiMove(values["center"], index=index))
        self.metrics["drag_to_log"].append(time.perf_counter() - t)
        if not ok and self.boxes is not None:
            self.boxes.draw(self.view, force=True)
            page = self.controller_page()
            if page is not None:
                page.editor.kf = None
        return ok

    def on_box_click(self, index: int, client_id: int) -> None:
        """A click on box `index`: selects it in the editor, for the tab in control and while editing only."""
        if client_id != self.controller:
            return
        v = self.view
        if v.phase not in ("practice", "teaching"):
            return
        if not v.editing:
            return
        self.act(R.GuiSelect(index))

    def preview(self, client) -> bool:
        """Ask the runner for a preview of the current skill; on a failure `client`'s camera turns to the failing box."""
        self._preview_client = client
        self.metrics["preview_click"].append(time.perf_counter())
        with self.lock:
            if self.boxes is not None:
                self.boxes.failed = None
        ok = self.act(R.PreviewRequest())
        if ok:
            self.say("The robot is planning the motion...", "preview-info")
        return ok

    # -- camera -----------------------------------------------------------------------------------------
    def _task_frame(self) -> tuple[np.ndarray, np.ndarray]:
        from ckf.tasks import get_task

        try:
            spec = get_task(self.view.get("task") or "practice")
            c = np.asarray(spec.area_center, float)
        except Exception:
            c = np.array([0.45, 0.0, 0.1])
        look = c + np.array([0.0, 0.16, -0.02])  # the panel is on the right: keep the task left of centre
        return look, look + np.array([0.7, -0.52, 0.42])

    def _camera_defaults(self) -> None:
        look, pos = self._task_frame()
        self.server.initial_camera.position = tuple(pos)
        self.server.initial_camera.look_at = tuple(look)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    def camera(self, client, which: str) -> None:
        """Point `client`'s camera at the task area ('task') or look down on it ('top')."""
        with self.lock:
            self._camera(client, which)

    def _camera(self, client, which: str, target=None) -> None:
        look, pos = self._task_frame()
        if which == "top":
            pos = look + np.array([-0.001, 0.0, 1.5])
        elif which == "box" and target is not None:
            look = np.asarray(target, float)
            pos = look + np.array([0.55, -0.45, 0.35])
        try:
            with client.atomic():
                client.camera.up_direction = (0.0, 0.0, 1.0)
                client.camera.position = tuple(map(float, pos))
                client.camera.look_at = tuple(map(float, look))
        except Exception:
            pass

    # -- the loop ------------------------------------------------------------------------------------
    def _set_task(self, task: str) -> None:
        if self.world is not None and self.world.task == task:
            return
        if self.world is not None:
            self.world.remove()
        if self.objects is None:
            self.objects = TaskObjects(self.server.scene)
        self.world = World(self.server.scene, task, hide=self.objects.set_task(task))
        if self.boxes is None:
            self.boxes = Boxes(self.server.scene, self.on_box_click)
        if self.practice is None:
            self.practice = PracticeScene(self.server.scene)
        self.practice.hide()
        for p in self.pages.values():
            if isinstance(p, ParticipantPage):
                p.hand.world = self.world
                p.hand.snap()
        self._camera_defaults()
        for c in self.server.get_clients().values():
            self._camera(c, "task")

    def step(self) -> None:
        """One frame: tick the runner, handle its notices, follow the hand, animate a preview and redraw the
        pages from the runner's view. Never waits for a runner busy learning."""
        with self.lock:
            r = self.runner
            # a runner busy in another thread (learning after "End demonstration" can take a while)
            # is not waited for: the arm, the gizmo and the page go on with the last view
            with r.unless_busy() as free:
                if free:
                    if not r.done:
                        try:
                            r.tick()
                        except Exception as e:  # never let a timer problem stop the page
                            print(f"warning: runner tick failed: {e!r}")
                    self.view = r.view()
                    if self._pending_qpos is not None:
                        q, final = self._pending_qpos
                        self._pending_qpos = None
                        self.send_qpos(q, final)
            self.busy = not free
            v = self.view
            while self.notices:
                self._notice(self.notices.popleft())
            if v.task and self.world.task != v.task:
                self._set_task(v.task)
                self._anim = None
                self.animating = False
            page = self.controller_page()
            kin_ok = (v.phase in ("practice", "teaching") and not v.locked and not v.paused
                      and not self.animating)
            if page is not None:
                page.hand.enabled = kin_ok and page.k_folder.visible
                page.hand.step(page.hand.enabled)
            self._animate()
            if not self.animating:
                self.world.pose(self.world.qpos, v.hand or "open")
                self.objects.live(v)
            self.boxes.draw(v if v.phase in ("practice", "teaching") else {}, clickable=bool(v.editing))
            for p in list(self.pages.values()):
                p.update(v)
            if self.exp_page is not None:
                self.exp_page.update(v)

    def _notice(self, n: R.Notice) -> None:
        if n.kind == "warning":  # the protocol's warning_s: the time left in words, not "0.1 minute(s)"
            left = time_phrase(n.data.get("remaining_s"))
            for c in self.server.get_clients().values():
                self._notifications.append(c.add_notification(
                    f"{left[0].upper()}{left[1:]} left", f"Please finish teaching: about {left} of teaching time is left.",
                    color="yellow", auto_close_seconds=15))
        elif n.kind == "locked":
            self.say("Time is up: teaching of this skill is over.", "error")
            self._anim, self.animating = None, False
        elif n.kind == "phase":
            self.say("")
            remove_all(self._notifications)  # the warning belongs to the teaching phase that ended
            if self.boxes is not None:
                self.boxes.failed = None
            self._anim, self.animating = None, False
            # every practice and teaching phase starts with the arm at the task's home pose
            self.world.pose(self.world.home, "open", force=True)
            page = self.controller_page()
            if page is not None:
                page.hand.snap()
        elif n.kind == "preview_planned":
            self._preview_planned(n.data)
        elif n.kind == "preview_result":
            self._preview_result(n.data)
        elif n.kind == "feedback_scene" and self.practice is not None:
            self.practice.show(n.data.get("scene") or {})
        elif n.kind == "feedback_result":
            self.metrics["feedback_result"].append(time.perf_counter())
        if n.kind == "phase" and self.practice is not None:
            self.practice.hide()

    def _preview_planned(self, data: dict) -> None:
        """The plan exists (its execution in the physics follows): the arm starts moving now."""
        motion = PreviewMotion(data.get("request_id"), data.get("plan") or {}, time.monotonic())
        if motion.moves:
            self._anim, self.animating = motion, True
            self.say("The robot is trying the skill: watch what happens.", "preview-info")

    def _preview_result(self, data: dict) -> None:
        words = preview_outcome(data)
        a = self._anim
        if a is None or a.request_id != data.get("request_id"):  # not played yet (no planned notice)
            a = PreviewMotion(data.get("request_id"), data.get("plan") or {}, time.monotonic())
            if a.moves:
                self._anim, self.animating = a, True
        a.attach(data, words)
        if not a.moves:  # nothing to play: the words at once
            self._anim, self.animating = None, False
            self._say_outcome(words)
        elif not (data.get("plan") or {}).get("success"):  # a planning failure needs no watching: say it now
            self._say_outcome(words)
            a.words = None

    def _say_outcome(self, words: tuple[bool, int | None, str]) -> None:
        ok, idx, text = words
        self.say(text, "preview" if ok else "preview-error")
        if self.boxes is not None:
            self.boxes.failed = idx if not ok else None
        if not ok and idx is not None:
            kfs = (self.view.get("skill") or {}).get("keyframes") or []
            if 0 <= idx < len(kfs) and self._preview_client is not None:
                self._camera(self._preview_client, "box", kfs[idx]["center"])

    def _animate(self) -> None:
        a = self._anim
        if a is None:
            return
        now = time.monotonic()
        if a.words is not None and a.finished(now):
            self._say_outcome(a.words)
            a.words = None  # said once
        if a.over(now):
            self._anim, self.animating = None, False
            self.world.pose(self.world.qpos, self.view.get("hand") or "open", force=True)
            self.objects.live(self.view)  # back to the live world's poses
            return
        q, hand, poses = a.at(now)
        # the preview's arm is drawn, not recorded: the participant's joints come back when it ends
        held = self.world.qpos.copy()
        self.world.pose(q, hand)
        self.world.qpos = held
        if poses is not None:
            self.objects.show(poses)
        if not a.first_frame_shown:
            a.first_frame_shown = True
            self.metrics["preview_motion"].append(time.perf_counter())


def task_object(spec) -> tuple[float, float, float]:
    """Where a task's work starts: its grasped object, else its goal's object, else its area."""
    for name in (getattr(spec.grasp, "object", None), getattr(spec.goal, "object", None)):
        if name:
            try:
                return tuple(spec.object(name).pos)
            except KeyError:
                pass
    return tuple(spec.area_center)


def _render_scale_script(scale: float) -> str:
    """A script run before viser's app: the page's URL gets `fixedDpr=scale` unless it names one
    (viser reads it once, at start; the URL keeps it across reloads)."""
    if not 0.1 <= scale <= 4.0:
        raise ValueError(f"render_scale {scale}: a fraction of the screen's pixels, 0.1 to 4")
    return ("<script>(function(){var u=new URL(window.location.href);"
            f"if(!u.searchParams.has('fixedDpr')){{u.searchParams.set('fixedDpr','{scale:g}');"
            "window.history.replaceState(null,'',u.toString());}})();</script>")



