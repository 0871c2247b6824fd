"""Planning speed figures on this machine: `python benchmarks/planning.py [--quick]`.

Prints medians and p90s of: one c-keyframe in the platter scene (with and without obstacles);
collision checks per second of the planner's checker (through OMPL's SpaceInformation.isValid,
i.e. the Python callback the planner uses) against a raw MuJoCo loop on the same states; the
preview of a 5-keyframe skill; and the wall time of 30 skills x 15 environments.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402


def stats(xs) -> str:
    xs = np.asarray(xs) * 1e3
    return f"p50 {np.median(xs):7.1f} ms   p90 {np.percentile(xs, 90):7.1f} ms   (n={len(xs)})"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, skip 30x15")
    args = ap.parse_args()
    import mujoco

    from ckf.environments import load_environments
    from ckf.planning import clear_ik_memo, get_planner, skill_from_natural
    from ckf.planning import plan_skill as _plan_skill

    def plan_skill(*a, **kw):
        # cold IK memo (ckf.planning._ik) for every timed plan, so that figures stay comparable
        # with those measured before the memo existed (a repeated plan would hit it)
        clear_ik_memo()
        return _plan_skill(*a, **kw)
    from ckf.robustness import evaluate_many
    from ckf.scenes import build_scene
    from ckf.skill import CKeyframe, Skill

    reps = 10 if args.quick else 40
    nat = skill_from_natural("platter")
    one = Skill("place", "platter", (nat.keyframes[2],))

    scene = build_scene("platter")
    plan_skill(one, scene)  # warm up
    t_free = [plan_skill(one, scene, seed=s).planning_time_s for s in range(reps)]
    ok_free = sum(plan_skill(one, scene, seed=s).success for s in range(reps))
    print(f"one c-keyframe, platter, no obstacles:   {stats(t_free)}  success {ok_free}/{reps}")

    envs = load_environments("platter")
    scenes = [build_scene("platter", e.obstacles) for e in envs]
    t_obs, ok_obs = [], 0
    for s in range(max(1, reps // 10)):
        for sc in scenes:
            p = plan_skill(one, sc, seed=s)
            t_obs.append(p.planning_time_s)
            ok_obs += p.success
    print(f"one c-keyframe, platter, 15 obstacle envs: {stats(t_obs)}  success {ok_obs}/{len(t_obs)}")

    # checker throughput: OMPL's isValid (the planner's path to the checker) vs a raw MuJoCo loop
    sc = scenes[3]
    pl = get_planner(sc)
    kin = sc.kin
    rng = np.random.default_rng(0)
    qs = rng.uniform(kin.lower, kin.upper, size=(4000, 6))
    states = [pl._state(q) for q in qs]
    kin.set_hand("open")
    m, d = sc.model, sc.data
    adr = kin.qpos_adr
    best_raw = best_chk = np.inf
    for _ in range(3):
        t = time.perf_counter()
        nfree_raw = 0
        a0 = int(adr[0])  # the arm's joints are contiguous in qpos, as the checker assumes
        for q in qs:
            d.qpos[a0:a0 + 6] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            nfree_raw += d.ncon == 0
        best_raw = min(best_raw, time.perf_counter() - t)
        si = pl.si
        t = time.perf_counter()
        nfree_chk = 0
        for s in states:
            nfree_chk += si.isValid(s)
        best_chk = min(best_chk, time.perf_counter() - t)
    assert nfree_raw == nfree_chk
    raw_rate, chk_rate = len(qs) / best_raw, len(qs) / best_chk
    print(f"collision checks/s (random states, {len(sc.obstacles)} obstacles, {100 * nfree_raw / len(qs):.0f}% free): "
          f"raw MuJoCo loop {raw_rate:,.0f}/s, planner checker {chk_rate:,.0f}/s, ratio {chk_rate / raw_rate:.2f}")

    # preview of a 5-keyframe skill: approach, grasp, lift, place, retreat
    k = nat.keyframes
    approach = k[0].replace(center=k[0].center + np.array([0, 0, 0.1]), half_extents=np.array([0.03, 0.03, 0.02]),
                            hand="open")
    retreat = k[2].replace(center=k[2].center + np.array([0, 0, 0.12]), half_extents=np.array([0.05, 0.05, 0.03]))
    five = Skill("five", "platter", (approach, k[0], k[1], k[2], retreat))
    t5, ok5 = [], 0
    for s in range(reps):
        p = plan_skill(five, scene, seed=s)
        t5.append(p.planning_time_s)
        ok5 += p.success
    print(f"preview, 5-keyframe skill, no obstacles:  {stats(t5)}  success {ok5}/{reps}")
    t5o = [plan_skill(five, sc_, seed=0).planning_time_s for sc_ in scenes]
    print(f"preview, 5-keyframe skill, 15 obstacle envs: {stats(t5o)}")

    if not args.quick:
        scales = np.linspace(0.05, 1.2, 30)
        skills = [skill_from_natural("platter", scale=float(s), name=f"s{i}") for i, s in enumerate(scales)]
        t = time.perf_counter()
        res = evaluate_many(skills, "platter", n_jobs=2)
        wall = time.perf_counter() - t
        how = "forked" if __import__("ckf.robustness").robustness._fork_ok() else "joblib loky"
        print(f"30 skills x 15 environments (platter, 2 {how} workers): {wall:.1f} s wall, "
              f"{sum(r.successes for r in res)}/{30 * 15} successes")
        # CPU per evaluation, in this process (the loky workers' CPU is not visible here); load on
        # a shared machine inflates wall times, much less CPU times
        t, c = time.perf_counter(), time.process_time()
        ser = evaluate_many(skills, "platter", n_jobs=1)
        cpu, swall = time.process_time() - c, time.perf_counter() - t
        same = [r.outcomes() for r in ser] == [r.outcomes() for r in res]
        print(f"  serial: {swall:.1f} s wall, CPU {1e3 * cpu / (30 * 15):.1f} ms per skill-environment "
              f"(incl. building 15 scenes), same outcomes as parallel: {same}")
        try:
            print(f"  load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        except OSError:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
