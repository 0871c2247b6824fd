"""Loads the teaching model into Studio and steps it; publishes the session state to the viewer.

`TeachScene` (a SimPlugin) builds the model for the session's current task on `LoadModelEvent`
(and again when the task changes), and replaces Studio's StepControl: each `StepEvent` it
- plays a preview back kinematically when one is running,
- in kinesthetic mode, steps physics with the arm compliant (actuator targets follow the joints,
  gravity compensated) while the weld pulls the wrist to the drag handle; a handle that is not
  being dragged sits on the wrist, so letting go leaves the arm where it is,
- otherwise holds the arm still at its hold pose (home) with the weld off,
then paces the loop to ~60 Hz. After each step it sends a `TeachSnapshot` when the session's
state changed, ticks the session's timers and logs the arm state at 30 Hz.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco.studio import messages, plugin

from ckf import robot
from study.teach import scene
from study.teach.bridge import TeachContext
from study.teach.messages import TeachSnapshot

FRAME_S = 1.0 / 60.0
ROBOT_STATE_S = 1.0 / 30.0
PUBLISH_S = 1.0 / 15.0


class TeachScene(plugin.SimPlugin):
    def __init__(self, ctx: TeachContext):
        self.ctx = ctx
        self._models: dict[str, scene.TeachModel] = {}
        self._task = None
        self._mode = None
        self._last_state_json = ""
        self._next_frame = 0.0
        self._next_robot_state = 0.0
        self._next_publish = 0.0
        self._mocap_prev: np.ndarray | None = None
        self.hold_qpos: np.ndarray | None = None

    # -- model ------------------------------------------------------------------------------
    def model_for(self, task: str) -> scene.TeachModel:
        if task not in self._models:
            self._models[task] = scene.build_teach_model(task)
        return self._models[task]

    @messages.handler
    def on_load_model(self, event: messages.LoadModelEvent) -> bool:
        if event.path:
            return False
        self.ctx.invalidate(action=True)
        st = self.ctx.state()
        tm = self.model_for(st["task"])
        task = st["task"]
        data = mujoco.MjData(tm.model)
        scene.reset_data(tm, data, hand=st["hand"])
        self._task = task
        self.ctx.tm = tm
        self.hold_qpos = tm.home_qpos.copy()
        self._mocap_prev = None
        self.handle.set_model(tm.model, data=data)
        return True

    # -- drags ------------------------------------------------------------------------------
    @messages.handler
    def on_pre_step(self, event: messages.PreStepEvent) -> None:
        """Mocap poses that differ from what the sim left them at were dragged in the viewer."""
        self.ctx.invalidate()
        d = event.data
        cur = np.concatenate([d.mocap_pos, d.mocap_quat], axis=1)
        if self._mocap_prev is not None and self._mocap_prev.shape == cur.shape:
            moved = np.flatnonzero(np.any(np.abs(cur - self._mocap_prev) > 1e-9, axis=1))
            now = time.monotonic()
            for m in moved:
                self.ctx.last_drag[int(m)] = now

    # -- stepping ---------------------------------------------------------------------------
    @messages.handler
    def on_step(self, event: messages.StepEvent) -> bool:
        tm = self.ctx.tm
        if tm is None or event.model is not tm.model:
            self._pace()
            return True
        m, d = event.model, event.data
        st = self.ctx.state()
        mode = st["mode"]
        hand = st["hand"]
        if mode != self._mode:
            self._on_mode_change(mode, d)
        pb = self.ctx.playback
        if pb is not None:
            self._playback(pb, m, d)
        elif mode == "kinesthetic":
            d.eq_active[tm.weld] = 1
            if not self.ctx.dragging(tm.handle_mocap):
                scene.snap_handle(tm, d)
            scene.hold(tm, d, hand)
            n = max(1, int(round(FRAME_S / m.opt.timestep)))
            for _ in range(n):
                scene.hold(tm, d, hand)
                mujoco.mj_step(m, d)
            self.hold_qpos = d.qpos[tm.arm_qpos_adr].copy()
        else:
            d.eq_active[tm.weld] = 0
            d.qpos[tm.arm_qpos_adr] = self.hold_qpos
            d.qpos[tm.finger_qpos_adr] = robot.HAND_QPOS[hand]
            d.qvel[:] = 0
            mujoco.mj_forward(m, d)
            scene.snap_handle(tm, d)
            scene.hold(tm, d, hand)
        self._pace()
        return True

    def _on_mode_change(self, mode: str, d: mujoco.MjData) -> None:
        tm = self.ctx.tm
        self._mode = mode
        self.ctx.playback = None
        if mode != "kinesthetic":
            self.hold_qpos = tm.home_qpos.copy()
        d.qvel[:] = 0

    def _playback(self, pb: dict, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        tm = self.ctx.tm
        times = np.asarray(pb["times"], float)
        qpos = np.asarray(pb["qpos"], float)
        t = time.monotonic() - pb["t0"]
        if times.size == 0 or t > times[-1] + pb.get("hold_s", 1.0):
            self.ctx.playback = None
            return
        tt = min(t, times[-1])
        q = np.array([np.interp(tt, times, qpos[:, j]) for j in range(qpos.shape[1])])
        hands = pb.get("hands") or []
        hand = hands[int(np.searchsorted(times, tt, side="right")) - 1] if hands else "open"
        d.eq_active[tm.weld] = 0
        d.qpos[tm.arm_qpos_adr] = q
        d.qpos[tm.finger_qpos_adr] = robot.HAND_QPOS.get(hand, robot.HAND_QPOS["open"])
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        scene.snap_handle(tm, d)

    def _pace(self) -> None:
        now = time.monotonic()
        if self._next_frame <= now:
            self._next_frame = now + FRAME_S
            time.sleep(0.001)
        else:
            time.sleep(self._next_frame - now)
            self._next_frame += FRAME_S

    # -- after the step ---------------------------------------------------------------------
    @messages.handler
    def on_post_step(self, event: messages.PostStepEvent) -> None:
        d = event.data
        session = self.ctx.session
        session.tick()
        self.ctx.invalidate()
        st = self.ctx.state()
        tm = self.ctx.tm
        if tm is not None and event.model is tm.model:
            now = time.monotonic()
            if now >= self._next_robot_state and st["mode"]:
                self._next_robot_state = now + ROBOT_STATE_S
                session.robot_state(d.qpos[tm.arm_qpos_adr], st["hand"])
            self._mocap_prev = np.concatenate([d.mocap_pos, d.mocap_quat], axis=1).copy()
        if st["task"] != self._task and self._task is not None:
            self.handle.reload()  # a new task: a new scene (the page's client loads the new model in place)
            return
        self.publish(st)

    def publish(self, st: dict | None = None) -> None:
        """Send the state when it changed: at once after an action, else at most 15 times a second."""
        now = time.monotonic()
        if not self.ctx.dirty and now < self._next_publish:
            return
        self.ctx.dirty = False
        self._next_publish = now + PUBLISH_S
        snap = TeachSnapshot.of(st if st is not None else self.ctx.state())
        if snap.state_json != self._last_state_json:
            self._last_state_json = snap.state_json
            self.handle.send_to_viewer(snap)
