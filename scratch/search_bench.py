"""In-process: explore briefly, then picture goals at random reachable poses (each from the same start state)."""
import argparse, copy, json, math, sys, time
from pathlib import Path
import numpy as np
from benchmarks.inprocess import InProcessBus, Recorder, SERVICES, _wire, service_configs
from benchmarks.reach import draw_goal_poses
from evaluation.explore import add_run_args, build_compose
from evaluation.goals import ShortestPaths, array_image
from evaluation.harness import Limits
from evaluation.preflight import world_of
from evaluation.report import RunRecord
from schemas.mission import Mission, MissionKind
from schemas.planner import Decision
from services.simulator.core import Simulator
from services.simulator.pictures import goal_picture
from worlds.maps import load_world

p = argparse.ArgumentParser()
add_run_args(p)
p.add_argument("--explore-steps", type=int, default=2)
p.add_argument("--goals", type=int, default=6)
p.add_argument("--kinds", default="panorama,front")
p.add_argument("--reach-steps", type=int, default=100)
p.add_argument("--goal-seed", type=int, default=1)
a = p.parse_args()
spec = world_of(build_compose(a, Path("/nonexistent-inprocess"), name="inprocess"))
world = load_world(spec)
def explored():
    bus = InProcessBus()
    configs = service_configs(a)
    record = RunRecord(world=world.name, parameters={})
    rec = Recorder(bus, record, Limits(max_steps=a.explore_steps, max_distance_m=1e9, max_wall_s=1e9))
    handlers = {}
    for name, (_c, build) in SERVICES.items():
        sp, h = build(configs[name], bus)
        _wire(bus, sp, h)
        handlers[name] = h
    for name in SERVICES:
        s = getattr(handlers[name], "on_start", None)
        for out in (s() if s else None) or ():
            bus.publish(out)
    while rec.truth is None and bus.step():
        pass
    bus.publish(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    while not rec.done_reason and bus.step():
        pass
    return bus, handlers, rec, record


bus, handlers, rec, record = explored()
t = rec.truth
rng = np.random.default_rng(a.goal_seed)
poses = draw_goal_poses(world, record.observation_points, (t.true_x_m, t.true_y_m), a.goals, rng, ShortestPaths(world))
print(json.dumps(poses), file=sys.stderr)
sim = Simulator.from_world(spec, seed=0)
results = []
for kind in a.kinds.split(","):
    for k, (gx, gy, gyaw, band) in enumerate(poses):
        bus, handlers, rec, record = explored()
        sim.teleport(gx, gy, gyaw)
        img = goal_picture(sim, view=kind)
        decisions = []
        bus.subscribe(Decision, decisions.append, lambda k, e: None)
        rec.limits = Limits(max_steps=rec.record.steps + a.reach_steps, max_distance_m=1e9, max_wall_s=1e9)
        rec.done_reason = ""
        nearest = min(math.hypot(x - gx, y - gy) for x, y in rec.record.observation_points)
        t0 = time.time()
        bus.publish(Mission(mission_id=2, kind=MissionKind.REACH, goal_image=array_image(img), exploration_weight=0.0))
        while not rec.done_reason and bus.step():
            pass
        t = rec.truth
        err = math.hypot(t.true_x_m - gx, t.true_y_m - gy)
        passed = min(math.hypot(s.x_m - gx, s.y_m - gy) for s in rec.record.truth)
        says = bool(decisions) and decisions[-1].done and "goal reached" in decisions[-1].reason
        outcome = ("reached" if err <= 1.0 else "false_reach") if says else (
            "not_found" if decisions and decisions[-1].done else rec.done_reason)
        probes = sum(1 for d in decisions if d.diagnostics and d.diagnostics.stage.value == "goal_probe")
        r = {"kind": kind, "goal": k, "band": band, "xy": [round(gx, 3), round(gy, 3), round(gyaw, 3)], "outcome": outcome,
             "err_m": round(err, 2), "passed_m": round(passed, 2), "nearest_look_m": round(nearest, 2),
             "steps": len(decisions), "probes": probes, "wall_s": round(time.time() - t0, 1),
             "reason": decisions[-1].reason[:90] if decisions else ""}
        results.append(r)
        print(json.dumps(r), file=sys.stderr, flush=True)
summary = {}
for kind in a.kinds.split(","):
    mine = [r for r in results if r["kind"] == kind]
    n = len(mine)
    summary[kind] = {o: round(sum(r["outcome"] == o for r in mine) / n, 3) for o in ("reached", "false_reach", "not_found")}
    summary[kind]["other"] = round(sum(r["outcome"] not in ("reached", "false_reach", "not_found") for r in mine) / n, 3)
    summary[kind]["n"] = n
    summary[kind]["median_steps"] = float(np.median([r["steps"] for r in mine]))
print(json.dumps(summary))
