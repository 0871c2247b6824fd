"""Kinesthetic guiding on a screen: a gizmo on the robot's hand; the arm follows by the project's IK.

The participant drags the gizmo's arrows to move the hand and its rings to turn it (the plane
squares are not drawn: the instructions do not name them, and each costs the browser a draw).
Each drag step only stores the target (the gizmo's callbacks are async, so the steps keep their
order) and wakes the guide's own thread, which at once solves IK (`ckf.robot.Kinematics.ik`,
warm-started from the current joints), draws the arm there and reports the joints to the runner
(`RobotState`), holding the front end's lock (`lock`) as the page's loop does: the arm does not
wait for the next loop step (~15 ms of a 30 Hz loop). The loop also calls `step`, so nothing is
lost if the thread is late. Nothing else moves the arm: there is no
physics, so when nothing is dragged the joints are exactly what they were (no drift, also
while paused: then the gizmo is hidden). At release the gizmo snaps back onto the hand, so
where the hand could not follow the gizmo does not stay where the hand is not.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

GIZMO = "/hand_gizmo"
SEND_EVERY_S = 1 / 30


class HandGuide:
    """The kinesthetic gizmo on the robot's hand in one tab: drags move the arm by IK and report its
    joints to the runner (module docstring)."""

    def __init__(self, client_scene, world, send_qpos, lock=None):
        """`send_qpos(qpos, final)` reports joints to the runner; returns False if it refused them.
        `lock` guards the world (the page's loop holds it while it steps)."""
        self.world = world
        self.send_qpos = send_qpos
        self.world_lock = lock if lock is not None else threading.RLock()
        self.enabled = False  # whether a drag may move the arm now (set by the page's loop)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopped = False
        self._target: tuple[np.ndarray, np.ndarray] | None = None
        self._released = False
        self._last_send = 0.0
        self.dragging = False
        self.unreachable = False
        self.drag_started_at: float | None = None
        self.first_motion_s: float | None = None  # drag start -> first arm move (benchmarks)
        # per arm move: (target arrived, loop step began, IK solved, arm pose sent), perf_counter s
        self.stages: collections.deque = collections.deque(maxlen=2000)
        self._target_at = 0.0
        pos, quat = world.fk(world.qpos)
        self.gizmo = client_scene.add_transform_controls(
            GIZMO, scale=0.22, line_width=3.0, position=tuple(pos), wxyz=tuple(quat), depth_test=False,
            disable_sliders=True)

        @self.gizmo.on_update
        async def _(ev) -> None:
            with self._lock:
                if ev.phase == "start":
                    self.dragging = True
                    self.drag_started_at = time.perf_counter()
                self._target = (np.array(ev.target.position, float), np.array(ev.target.wxyz, float))
                self._target_at = time.perf_counter()
                if ev.phase == "end":
                    self._released = True
            self._wake.set()

        self._thread = threading.Thread(target=self._follow, name="hand-guide", daemon=True)
        self._thread.start()

    def _follow(self) -> None:
        """The guide's thread: follow each drag step as it arrives."""
        while not self._stopped:
            if not self._wake.wait(0.5):
                continue
            self._wake.clear()
            if self._stopped:
                return
            try:
                with self.world_lock:
                    self.step(self.enabled)
            except Exception:  # a drawing bug must not end the participant's session
                import traceback
                traceback.print_exc()

    def set_enabled(self, on: bool) -> None:
        """Show (True) or hide the gizmo: hidden, the hand cannot be dragged."""
        self.gizmo.visible = bool(on)

    def snap(self) -> None:
        """Put the gizmo on the hand (after a drag, a new task, a preview)."""
        pos, quat = self.world.fk(self.world.qpos)
        self.gizmo.position = tuple(map(float, pos))
        self.gizmo.wxyz = tuple(map(float, quat))

    def step(self, enabled: bool) -> bool:
        """Follow a pending drag target; returns True if the arm moved."""
        t_step = time.perf_counter()
        with self._lock:
            target, released, t_target = self._target, self._released, self._target_at
            self._target, self._released = None, False
        if target is None and not released:
            return False
        if not enabled:
            self.dragging = False
            self.snap()
            return False
        moved = False
        if target is not None:
            pos, quat = target
            w = self.world
            r = w.kin.ik(pos, quat, w.qpos, max_iter=40)
            t_ik = time.perf_counter()
            q = r.qpos if w.kin.within_limits(r.qpos) else None
            self.unreachable = not r.success and r.pos_error > 0.02
            if q is not None and not np.allclose(q, w.qpos, atol=1e-9):
                w.pose(q, w.hand)
                moved = True
                self.stages.append((t_target, t_step, t_ik, time.perf_counter()))
                if self.first_motion_s is None and self.drag_started_at is not None:
                    self.first_motion_s = time.perf_counter() - self.drag_started_at
                now = time.monotonic()
                if now - self._last_send >= SEND_EVERY_S:
                    self._last_send = now
                    self.send_qpos(q, False)
        if released:
            self.dragging = False
            self.send_qpos(self.world.qpos, True)
            self.snap()
        return moved

    def stop(self) -> None:
        """End the guide's thread (the gizmo stays)."""
        self._stopped = True
        self._wake.set()

    def remove(self) -> None:
        """End the guide's thread and take the gizmo off the scene."""
        self.stop()
        try:
            self.gizmo.remove()
        except Exception:
            pass
