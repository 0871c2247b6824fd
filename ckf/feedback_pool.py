"""Practice-scene evaluation on worker processes (issue 13: edit-to-meter).

Live feedback evaluates a skill in 15 practice scenes after every edit. In the page's own process
that work competes with the page's loop and viser's thread for one interpreter lock and uses one
core. `FeedbackPool(task, environments, seed=, config=, workers=2)` starts worker processes
(fresh interpreters: safe in a process that runs threads; each pays interpreter start, imports and its scene
builds once, ~1-3 s, in the background; `python -m ckf.feedback_pool`, connected back over a
private Unix socket) that each keep their own `IncrementalEvaluator` of ALL
the environments and evaluate the scene indices they are given (worker w of n: w, w + n, ...).
Every scene keeps its index, hence its planning seed, and each worker sees every edit of the
skill for its scenes, so its caches hold what the in-process evaluator's would: the results are
exactly those of `IncrementalEvaluator.evaluate` (tested).

    pool.ready()                 # False while the workers start (callers evaluate in-process)
    pool.evaluate(skill, superseded=fn)  # EnvironmentResults in scene order; raises Superseded
                                 # as soon as fn() is true (the workers stop after their scene)
    pool.last_cpu_s              # the workers' CPU of the last evaluation
    pool.close()
"""

from __future__ import annotations

import dataclasses
import os
import time
from multiprocessing.connection import wait
from typing import Callable, Sequence

from ckf.environments import Environment
from ckf.planning import PlannerConfig
from ckf.robustness import EnvironmentResult
from ckf.skill import Skill


class Superseded(Exception):
    """A newer skill arrived: this evaluation was abandoned."""


class PoolBroken(RuntimeError):
    """A worker died or failed; callers evaluate in their own process instead."""


def default_workers() -> int:
    """Worker processes for live feedback: CKF_FEEDBACK_WORKERS, else 2 on a machine with at
    least 4 cores (0: evaluation in the page's process). On this project's 2-core machines, with
    the browser rendering in software on the same cores, the workers did not shorten edit-to-meter
    measurably (benchmarks/README.md), so they are off there by default."""
    raw = os.environ.get("CKF_FEEDBACK_WORKERS")
    if raw is not None:
        try:
            return max(0, int(raw))
        except ValueError:
            raise ValueError(f"CKF_FEEDBACK_WORKERS must be a whole number of worker processes, not {raw!r}") from None
    return 2 if (os.cpu_count() or 1) >= 4 else 0


def _worker(conn) -> None:
    """A worker's loop: build the evaluator from the first message, then evaluate requests;
    a message waiting between two scenes (a newer request, or a cancel) ends the current one."""
    from ckf.incremental import IncrementalEvaluator

    task, seed, config, env_dicts = conn.recv()
    envs = [Environment.from_dict(d, task) for d in env_dicts]
    ev = IncrementalEvaluator(task, envs, seed=seed, config=PlannerConfig(**config))
    conn.send(("ready", None, None))
    msg = None
    while True:
        if msg is None:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
        if msg is None or msg[0] == "stop":
            return
        if msg[0] != "eval":  # a cancel: nothing to do
            msg = None
            continue
        _, rid, skill_dict, indices = msg
        msg = None
        try:
            skill = Skill.from_dict(skill_dict, "<feedback>")
            for i in indices:
                if conn.poll():  # superseded: stop after the scene in hand
                    msg = conn.recv()
                    break
                c = time.process_time()
                row = ev.evaluate_scene(skill, i).to_dict()
                conn.send((rid, i, (row, time.process_time() - c)))
            else:
                conn.send((rid, "done", None))
        except (EOFError, OSError):
            return
        except Exception as e:  # reported to the caller, which logs it; the worker stays
            conn.send((rid, "error", f"{type(e).__name__}: {e}"))


def _main(argv: list[str]) -> None:
    """`python -m ckf.feedback_pool ADDRESS KEY`: one worker, connected back to its pool. Started
    as a plain interpreter (not multiprocessing's spawn, which re-runs the parent's __main__)."""
    from multiprocessing.connection import Client

    conn = Client(argv[0], family="AF_UNIX", authkey=bytes.fromhex(argv[1]))
    try:
        _worker(conn)
    finally:
        conn.close()


class FeedbackPool:
    """Worker processes that evaluate a skill in a task's practice scenes, the scenes split among them
    (live feedback on 2+ cores). ValueError for fewer than one worker."""

    def __init__(self, task: str, environments: Sequence[Environment], *, seed: int = 0,
                 config: PlannerConfig | None = None, workers: int = 2):
        import secrets
        import subprocess
        import sys
        import tempfile
        from multiprocessing.connection import Listener

        if workers < 1:
            raise ValueError("a FeedbackPool needs at least one worker")
        self.n_scenes = len(environments)
        self._rid = 0
        self.last_cpu_s = 0.0
        self._procs: list = []
        self._conns: list = []
        self._ready: list[bool] = []
        self.broken = False
        init = (task, int(seed), dataclasses.asdict(config or PlannerConfig()), [e.to_dict() for e in environments])
        key = secrets.token_bytes(16)
        self._dir = tempfile.mkdtemp(prefix="ckf-feedback-")
        address = os.path.join(self._dir, "pool")
        listener = Listener(address, family="AF_UNIX", authkey=key)
        try:
            n = min(workers, max(1, self.n_scenes))
            for _ in range(n):
                self._procs.append(subprocess.Popen(
                    [sys.executable, "-m", "ckf.feedback_pool", address, key.hex()],
                    # (errors come back over the connection; stderr would carry the bindings'
                    # exit-time noise into the session's terminal)
                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            sock = getattr(getattr(listener, "_listener", None), "_socket", None)
            if sock is not None:
                sock.settimeout(60.0)  # a worker that cannot start must not hang its caller
            for _ in range(n):
                conn = listener.accept()
                conn.send(init)
                self._conns.append(conn)
                self._ready.append(False)
        except Exception:
            self.close()
            raise
        finally:
            listener.close()

    def _alive(self) -> bool:
        return all(p.poll() is None for p in self._procs)

    def ready(self) -> bool:
        """All workers have built their scenes (never blocks)."""
        if self.broken:
            return False
        try:
            for w, conn in enumerate(self._conns):
                while not self._ready[w] and conn.poll():
                    if conn.recv()[0] == "ready":
                        self._ready[w] = True
        except (EOFError, OSError):
            self.broken = True
            return False
        if not self._alive():
            self.broken = True
        return not self.broken and all(self._ready)

    def evaluate(self, skill: Skill, superseded: Callable[[], bool] | None = None) -> list[EnvironmentResult]:
        """The skill's result in every scene, in scene order; Superseded when `superseded()` turns true
        (the workers are told to stop), PoolBroken when a worker died or the pool is not ready."""
        if not self.ready():
            raise PoolBroken("the feedback workers are not ready")
        self._rid += 1
        rid = self._rid
        n = len(self._conns)
        sd = skill.to_dict()
        rows: dict[int, EnvironmentResult] = {}
        cpu = 0.0
        done = [False] * n
        conns = self._conns
        try:
            for w, conn in enumerate(conns):
                conn.send(("eval", rid, sd, list(range(w, self.n_scenes, n))))
            while not all(done):
                # block (without the interpreter lock) until a worker has sent something
                for conn in wait([c for w, c in enumerate(conns) if not done[w]], timeout=0.02):
                    w = conns.index(conn)
                    got_rid, what, body = conn.recv()
                    if got_rid != rid:
                        continue  # the tail of an abandoned request
                    if what == "done":
                        done[w] = True
                    elif what == "error":
                        raise RuntimeError(body)
                    else:
                        rows[int(what)] = EnvironmentResult.from_dict(body[0])
                        cpu += body[1]
                if superseded is not None and superseded():
                    for w, conn in enumerate(conns):
                        if not done[w]:
                            conn.send(("cancel", rid))  # the worker stops after the scene in hand
                    raise Superseded
                if not self._alive():
                    raise EOFError
        except (EOFError, OSError):
            self.broken = True
            raise PoolBroken("a feedback worker stopped") from None
        self.last_cpu_s = cpu  # the workers' CPU for this evaluation
        return [rows[i] for i in range(self.n_scenes)]

    def close(self) -> None:
        """Stop the workers (terminated if not gone in 2 s), remove its temporary folder; the pool is then broken."""
        import shutil

        for conn in self._conns:
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
        for p in self._procs:
            try:
                p.wait(timeout=2.0)
            except Exception:
                p.terminate()
                try:
                    p.wait(timeout=1.0)
                except Exception:
                    p.kill()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []
        self.broken = True
        shutil.rmtree(getattr(self, "_dir", ""), ignore_errors=True)


if __name__ == "__main__":
    import sys

    _main(sys.argv[1:])
