"""Live robustness feedback (issue 13): after each skill change, "your skill works in N of M practice scenes".

In a condition whose protocol entry says `feedback = "robustness"`, every new skill snapshot of a
practice or teaching phase (reason "learned": a finished demonstration; "edit": a GUI change;
"pre_edit": the K-GUI editor opening) is evaluated with `ckf.feedback.FeedbackEvaluator` in the
task's TRAINING scenes (never the test scenes the robustness measure uses). The result is logged
on /feedback (docs/log-format.md), announced as a "feedback_result" notice and shown in
`view()["feedback_result"]`. Without the option nothing of this runs, logs or shows.

`FeedbackMonitor` hangs on the runner's notices (it subscribes to "skill" and "phase"), so the
runner's event handling is unchanged. It reads the runner's public state (`ports.SessionState`)
and logs and notifies through a narrow port (`ports.SessionPort`: log, notify, lock, closed).
Like previews it never blocks the event loop: in "thread" mode a worker thread evaluates one
scene at a time and drops an evaluation as soon as a newer skill arrives (logged as "superseded"); "sync" evaluates inline (simulations: deterministic).
The same skill always gets the same result (fixed seed; results are also memoised by skill hash).
The `FeedbackLook(environment)` event (a participant opened a failing scene) is logged on
/feedback too; its handler is registered in the runner's HANDLERS table through `HANDLERS` here.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any, Callable

from ckf.skill import Skill
from study.log.records import FeedbackRecord
from study.session.events import EventRejected, Notice
from study.session.ports import SessionPort, SessionState

FEEDBACK_MODES = ("thread", "sync", "off")
#: Skill snapshot reasons that trigger an evaluation ("final" repeats the last snapshot).
TRIGGERS = ("learned", "edit", "pre_edit")
#: The feedback planner's seed: fixed, so one skill always gets one result (docs/study-runner.md).
FEEDBACK_SEED = 0


@dataclasses.dataclass(frozen=True)
class FeedbackLook:
    """The participant opened a practice scene (normally a failing one) to look at it."""

    environment: str


def condition_feedback(runner: SessionState) -> str:
    """The current condition's feedback option ("none" outside conditions)."""
    s = runner.step
    if not s.condition:
        return "none"
    try:
        return getattr(runner.protocol.condition(s.condition), "feedback", "none") or "none"
    except KeyError:
        return "none"


def result_fields(result) -> dict:
    """The /feedback "result" fields of a ckf.feedback.FeedbackResult (keyframes 0-based, as ckf)."""
    return {"skill_hash": result.skill_hash, "n_ok": result.n_ok, "n_planned": result.n_planned,
            "n_total": result.n_total, "worst_keyframe": result.worst_keyframe, "worst_count": result.worst_count,
            "worst_reason": result.worst_reason, "message": result.message(),
            "scenes": [{"environment": s.environment, "planned": s.planned, "task_done": s.task_done,
                        "keyframe": s.keyframe, "reason": s.reason} for s in result.scenes],
            "wall_s": round(result.wall_s, 5), "cpu_s": round(result.cpu_s, 5)}


def view_entry(msg: dict, current_hash: str | None, pending: bool) -> dict:
    """What a page shows of a logged result: the score, the worst c-keyframe numbered from 1."""
    wk = msg.get("worst_keyframe")
    return {"request_id": msg.get("request_id"), "skill_hash": msg.get("skill_hash"),
            "n_ok": msg.get("n_ok"), "n_total": msg.get("n_total"), "n_planned": msg.get("n_planned"),
            "worst_keyframe": wk + 1 if isinstance(wk, int) else None, "worst_count": msg.get("worst_count"),
            "reason": msg.get("worst_reason") or "", "message": msg.get("message") or "",
            "failing": [s["environment"] for s in msg.get("scenes") or [] if not s.get("task_done")],
            "failures": failure_groups(msg.get("scenes") or []),
            "current": msg.get("skill_hash") == current_hash, "pending": pending}


def failure_groups(scenes: list[dict]) -> list[dict]:
    """The failing scenes grouped by what failed, most scenes first: [{"count", "keyframe" (from
    1, or None), "reason"}]. The page gave the reason of one scene of fifteen."""
    groups: dict[tuple, int] = {}
    for s in scenes:
        if s.get("task_done"):
            continue
        k = s.get("keyframe")
        key = (k + 1 if isinstance(k, int) else None, str(s.get("reason") or "it did not succeed"))
        groups[key] = groups.get(key, 0) + 1
    return [{"count": n, "keyframe": k, "reason": r}
            for (k, r), n in sorted(groups.items(), key=lambda kv: (-kv[1], kv[0][0] or 0, kv[0][1]))]


class _Superseded(Exception):
    pass


class FeedbackMonitor:
    """Evaluates the runner's skill after each change in feedback conditions (see module docstring)."""

    def __init__(self, runner: SessionState, port: SessionPort, mode: str = "thread", seed: int = FEEDBACK_SEED,
                 max_memo: int = 512):
        """`runner`: the session read (step, skill, ...); `port`: how results are logged and announced."""
        if mode not in FEEDBACK_MODES:
            raise ValueError(f"feedback mode must be one of {', '.join(FEEDBACK_MODES)}, not {mode!r}")
        self.runner, self.mode, self.seed, self.max_memo = runner, mode, seed, max_memo
        self.port = port
        self.count = 0  # evaluations requested in this run (request ids)
        self.latest: dict | None = None  # the last /feedback result of this phase
        self._evaluators: dict[str, Any] = {}
        self._build_lock = threading.Lock()
        self._preparing: set[str] = set()  # tasks whose evaluator a background thread is building
        self._memo: dict[tuple[str, str], Any] = {}
        self._last_hash: str | None = None
        self._step: int | None = None  # the step (phase) `latest` belongs to
        self._cv = threading.Condition()
        self._slot: tuple[Skill, dict] | None = None  # the newest request waiting for the worker
        self._busy: dict | None = None  # the request the worker evaluates
        self._worker: threading.Thread | None = None
        self._stopping = False
        #: per task, worker processes evaluating the practice scenes (thread mode; ckf.feedback_pool)
        self._pools: dict[str, Any] = {}
        self.pool_evaluations = 0  # evaluations the pool answered (tests, benchmarks)
        self._last_from_pool = False
        runner.subscribe(self._on_notice)

    # -- what the runner and the page ask ------------------------------------------------------
    def active(self) -> bool:
        """Live feedback applies now: not off, the session not done, teaching a condition whose
        protocol feedback is "robustness"."""
        r = self.runner
        return (self.mode != "off" and not r.done and r.teaching is not None
                and condition_feedback(r) == "robustness")

    @property
    def pending(self) -> bool:
        """An evaluation is waiting or running."""
        with self._cv:
            return self._slot is not None or self._busy is not None

    def view(self) -> dict | None:
        """view()["feedback_result"]: None unless this is a feedback condition with a result."""
        if not self.active() or self.latest is None:
            return None
        skill = self.runner.skill
        return view_entry(self.latest, skill.content_hash() if skill is not None else None, self.pending)

    def scene(self, name: str) -> dict:
        """A practice scene of the current task (its obstacles, to draw it): Environment.to_dict()."""
        if not self.active():
            raise EventRejected("there is no practice-scene feedback in this condition")
        return self._evaluator(self.runner.step.task).environment(name).to_dict()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until no evaluation is waiting or running (tests, benchmarks); True if idle."""
        end = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            while self._slot is not None or self._busy is not None:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def close(self) -> None:
        """Stop the worker (a waiting request is dropped) and close the practice-scene worker pools."""
        with self._cv:
            self._stopping = True
            self._slot = None
            self._cv.notify_all()
            pools, self._pools = list(self._pools.values()), {}
        for pool in pools:
            if pool is not None:
                pool.close()

    def _start_pool(self, task: str) -> None:
        """Start the task's worker processes in the background (thread mode, 2+ cores): until
        they are ready, evaluations run in this process as before."""
        from ckf.feedback_pool import default_workers

        try:
            n = default_workers() if self.mode == "thread" else 0
        except ValueError as e:  # a bad CKF_FEEDBACK_WORKERS must not stop a participant's session
            import warnings
            warnings.warn(f"{e}; live feedback is evaluated in this process")
            n = 0
        with self._cv:
            if n < 1 or task in self._pools or self._stopping:
                return
            self._pools[task] = None  # starting

        def start() -> None:
            from ckf.feedback_pool import FeedbackPool

            try:
                ev = self._evaluator(task).evaluator
                pool = FeedbackPool(task, ev.environments, seed=ev.seed, config=ev.config, workers=n)
            except Exception:  # no pool: evaluations stay in this process
                return
            with self._cv:
                if self._stopping:
                    stale = pool
                else:
                    self._pools[task], stale = pool, None
            if stale is not None:
                stale.close()

        threading.Thread(target=start, name="feedback-pool-start", daemon=True).start()

    # -- triggers ------------------------------------------------------------------------------
    def _sync_step(self) -> None:
        """A new phase starts without feedback: the last one's result and waiting request are dropped."""
        step = getattr(self.runner, "step_i", None)
        if step == self._step:
            return
        self._step, self.latest, self._last_hash = step, None, None
        with self._cv:
            if self._slot is not None:
                self._log_superseded(self._slot[1], "the phase ended")
                self._slot = None

    def _on_notice(self, n: Notice) -> None:
        if n.kind not in ("phase", "skill"):
            return
        self._sync_step()
        if not self.active():
            return
        self._prepare(self.runner.step.task)
        self._start_pool(self.runner.step.task)
        if n.kind != "skill" or n.data.get("reason") not in TRIGGERS:
            return
        skill = self.runner.skill
        if skill is None or skill.content_hash() == self._last_hash:
            return
        self.request(skill, str(n.data.get("reason")))

    def request(self, skill: Skill, trigger: str) -> dict:
        """Evaluate `skill` (why: `trigger`) in the practice scenes: at once in sync mode, else in the
        worker thread, replacing a request still waiting (logged as superseded). Returns the request."""
        r = self.runner
        self._last_hash = skill.content_hash()
        self.count += 1
        s = r.step
        req = {"request_id": self.count, "skill_hash": self._last_hash, "condition": s.condition,
               "position": s.position, "task": s.task, "phase": s.phase, "trigger": trigger,
               "step_index": r.step_i, "t_request": r.now(), "seed": self.seed}
        if self.mode == "sync":
            self._evaluate(skill, req)
            return req
        with self._cv:
            if self._slot is not None:
                self._log_superseded(self._slot[1], "a newer skill arrived before it started")
            self._slot = (skill, req)
            if self._worker is None or not self._worker.is_alive():
                self._worker = threading.Thread(target=self._work, name="feedback", daemon=True)
                self._worker.start()
            self._cv.notify_all()
        self.port.notify("feedback_started", {"request_id": req["request_id"], "skill_hash": req["skill_hash"]})
        return req

    # -- evaluation ----------------------------------------------------------------------------
    def _evaluator(self, task: str):
        with self._build_lock:  # built once, by whichever thread asks first; the others wait for it
            if task not in self._evaluators:
                from ckf.feedback import FeedbackEvaluator
                self._evaluators[task] = FeedbackEvaluator(task, seed=self.seed)
            return self._evaluators[task]

    def _prepare(self, task: str) -> None:
        """Build the task's practice scenes and their collision proof in the background when a
        feedback phase starts, so that the participant's first edit does not wait for them."""
        if task in self._evaluators or task in self._preparing or self.mode != "thread":
            return
        self._preparing.add(task)  # (one thread a task, not one per edit while it builds)

        def build() -> None:
            try:
                self._evaluator(task)
            except Exception:  # the first request builds it again and reports what fails
                pass
            finally:
                self._preparing.discard(task)

        threading.Thread(target=build, name="feedback-prepare", daemon=True).start()

    def _work(self) -> None:
        while True:
            with self._cv:
                while self._slot is None and not self._stopping:
                    if not self._cv.wait(30.0) and self._slot is None:
                        self._worker = None  # idle: end the thread; the next request starts one
                        return
                if self._stopping:
                    self._busy = None
                    self._cv.notify_all()
                    return
                skill, req = self._slot
                self._slot, self._busy = None, req
            try:
                self._evaluate(skill, req, superseded=lambda: self._slot is not None or self._stopping)
            except _Superseded:
                self._log_superseded(req, "a newer skill arrived while it was evaluated")
            except Exception as e:  # the meter failing must never stop the session
                self._log_error(req, e)
            finally:
                with self._cv:
                    self._busy = None
                    self._cv.notify_all()

    def _compute(self, skill: Skill, task: str, superseded: Callable[[], bool] | None):
        from ckf.feedback import summarise
        from ckf.robustness import RobustnessResult

        key = (task, skill.content_hash())
        if key in self._memo:
            return self._memo[key], True
        fb = self._evaluator(task)
        if not skill.keyframes:
            result = fb.evaluate(skill)
        else:
            t, c = time.perf_counter(), time.process_time()
            rows = self._pool_rows(task, skill, superseded)
            if rows is None:  # no pool (yet): evaluate here (stops between scenes if superseded)
                rr = fb.evaluator.evaluate(skill, superseded)
                if rr is None:
                    raise _Superseded
                rows = list(rr.results)
            workers_cpu = self._pools[task].last_cpu_s if self._last_from_pool else 0.0
            rr = RobustnessResult(skill.name, skill.content_hash(), fb.task.name, fb.evaluator.seed, tuple(rows))
            result = summarise(rr, time.perf_counter() - t, time.process_time() - c + workers_cpu)
        if len(self._memo) >= self.max_memo:
            self._memo.clear()
        self._memo[key] = result
        return result, False

    def _pool_rows(self, task: str, skill: Skill, superseded):
        """The scenes' results from the task's worker processes; None if there are none ready."""
        from ckf.feedback_pool import PoolBroken, Superseded

        self._last_from_pool = False
        pool = self._pools.get(task)
        if pool is None or not pool.ready():
            return None
        try:
            rows = pool.evaluate(skill, superseded)
        except Superseded:
            raise _Superseded from None
        except PoolBroken:
            return None
        self.pool_evaluations += 1
        self._last_from_pool = True
        return rows

    def _evaluate(self, skill: Skill, req: dict, superseded: Callable[[], bool] | None = None) -> None:
        result, cached = self._compute(skill, req["task"], superseded)
        r, port = self.runner, self.port
        with port.lock:
            if port.closed():
                return
            msg = {"event": "result", **_context(req), **result_fields(result), "cached": cached,
                   "latency_s": round(max(0.0, r.now() - req["t_request"]), 5)}
            port.log(FeedbackRecord.of(**msg))
            if r.step_i != req["step_index"]:
                return  # logged for the record, but the page has moved on to another phase
            with self._cv:  # this request is done: the page's next look must not say "checking"
                if self._busy is req:
                    self._busy = None
                    self._cv.notify_all()
            self.latest = msg
            port.notify("feedback_result", {**msg, "view": self.view()})

    def _log_superseded(self, req: dict, why: str) -> None:
        port = self.port
        with port.lock:
            if not port.closed():
                port.log(FeedbackRecord.of(event="superseded", **_context(req), skill_hash=req["skill_hash"],
                                           why=why))

    def _log_error(self, req: dict, e: Exception) -> None:
        port = self.port
        with port.lock:
            if not port.closed():
                port.log(FeedbackRecord.of(event="error", **_context(req), skill_hash=req["skill_hash"],
                                           error=f"{type(e).__name__}: {e}"))

    # -- the look-at-a-scene event -------------------------------------------------------------
    def on_look(self, ev: FeedbackLook) -> None:
        """The participant opened practice scene `ev.environment`: log it and notify the page with
        the scene to draw; EventRejected outside feedback conditions."""
        r = self.runner
        if not self.active():
            raise EventRejected("there is no practice-scene feedback in this condition")
        scene = self.scene(str(ev.environment))  # KeyError -> rejected below
        s = r.step
        self.port.log(FeedbackRecord.of(event="look", condition=s.condition, position=s.position, task=s.task,
                                        phase=s.phase, environment=scene["name"],
                                        skill_hash=r.skill.content_hash() if r.skill is not None else None))
        self.port.notify("feedback_scene", {"environment": scene["name"], "scene": scene})


def _context(req: dict) -> dict:
    return {k: req[k] for k in ("condition", "position", "task", "phase", "trigger", "request_id", "seed",
                                "t_request")}


def _on_look(runner: SessionState, ev: FeedbackLook) -> None:
    try:
        runner.feedback.on_look(ev)
    except KeyError as e:
        raise EventRejected(str(e).strip("'\"")) from None


#: Entries for the runner's HANDLERS table (study.session.phases adds them).
HANDLERS: dict[type, Callable[[SessionState, Any], None]] = {FeedbackLook: _on_look}
