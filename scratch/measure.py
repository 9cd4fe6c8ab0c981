"""Measure the unseen-picture search in-process: explore N steps, then reach a picture; log every ViewMatch."""
import argparse, json, math, sys, time
from pathlib import Path
import numpy as np
from benchmarks.inprocess import InProcessBus, Recorder, SERVICES, _wire, service_configs
from evaluation.explore import add_run_args, build_compose
from evaluation.harness import Limits
from evaluation.preflight import world_of
from evaluation.report import RunRecord
from evaluation.goals import array_image
from schemas.mission import Mission, MissionKind
from schemas.perception import ViewMatch, ViewQuery
from schemas.planner import Decision
from services.simulator.core import Simulator
from services.simulator.pictures import goal_picture
from worlds.maps import load_world

p = argparse.ArgumentParser()
add_run_args(p)
p.add_argument("--explore-steps", type=int, default=2)
p.add_argument("--goal", default="-0.2,7.9,2.08")
p.add_argument("--view", default="panorama")
p.add_argument("--reach-steps", type=int, default=120)
a = p.parse_args(sys.argv[1:])
if not a.world or a.world == "warehouse_large":
    pass
gx, gy, gyaw = map(float, a.goal.split(","))
bus = InProcessBus()
configs = service_configs(a)
world = load_world(world_of(build_compose(a, Path("/nonexistent-inprocess"), name="inprocess")))
record = RunRecord(world=world.name, parameters={})
limits = Limits(max_steps=a.explore_steps, max_distance_m=1e9, max_wall_s=1e9)
rec = Recorder(bus, record, limits)
handlers = {}
for name, (_c, build) in SERVICES.items():
    spec, h = build(configs[name], bus)
    _wire(bus, spec, h)
    handlers[name] = h
for name in SERVICES:
    s = getattr(handlers[name], "on_start", None)
    for out in (s() if s else None) or ():
        bus.publish(out)
while rec.truth is None and bus.step():
    pass
start = (rec.truth.true_x_m, rec.truth.true_y_m, rec.truth.true_yaw_rad)
bus.publish(Mission(mission_id=1, kind=MissionKind.EXPLORE))
while not rec.done_reason and bus.step():
    pass
print("explored", rec.done_reason, record.steps, file=sys.stderr)
sim = Simulator.from_world(world_of(build_compose(a, Path("/nonexistent-inprocess"), name="inprocess")), seed=0)
sim.teleport(gx, gy, gyaw)
img = goal_picture(sim, view=a.view)
planner = handlers["planner"]
from schemas.belief import BeliefState
planner_belief = []
bus.subscribers[BeliefState].insert(0, planner_belief.append)
orig = bus.query
log = []
def query(req, cls, *, timeout_s):
    r = orig(req, cls, timeout_s=timeout_s)
    if isinstance(req, ViewQuery) and r is not None:
        t = rec.truth
        d = math.hypot(t.true_x_m - gx, t.true_y_m - gy)
        h = r.here
        b = planner_belief[-1] if planner_belief else None
        log.append({"true": (round(t.true_x_m, 2), round(t.true_y_m, 2)), "bel": b and (round(b.believed.x_m, 2), round(b.believed.y_m, 2), b.localised, b.current_place_id), "dist": round(d, 2), "here_p": h and round(h.probability, 3), "here_score": h and round(h.score, 3),
                    "here_gap": h and round(h.gap, 3), "here_step": h and h.step, "looks": r.look_count,
                    "cands": [(c.place_id, round(c.probability, 3), round(c.score, 3)) for c in r.candidates[:2]]})
    return r
bus.query = query
planner.bus = bus
decisions = []
bus.subscribe(Decision, lambda m: decisions.append((m.step, m.mode.value, m.done, m.reason[:120],
    planner.goal.picture.posterior if planner.goal and planner.goal.picture else None)), lambda k, e: None)
rec.limits = Limits(max_steps=record.steps + a.reach_steps, max_distance_m=1e9, max_wall_s=1e9)
rec.done_reason = ""
bus.publish(Mission(mission_id=2, kind=MissionKind.REACH, goal_image=array_image(img), exploration_weight=0.0))
while not rec.done_reason and bus.step():
    pass
t = rec.truth
for i, e in enumerate(log):
    dd = decisions[i] if i < len(decisions) else None
    print(json.dumps(e), dd and dd[1:], dd and round(dd[4], 3) if dd and dd[4] is not None else "")
print("END", rec.done_reason, "final dist", round(math.hypot(t.true_x_m - gx, t.true_y_m - gy), 2), decisions[-1][3] if decisions else "")
g = planner.graph
x0, y0, th = start
import numpy as np
for i in range(g.size):
    bx, by = g.x_m[i], g.y_m[i]
    wx, wy = x0 + math.cos(th) * bx - math.sin(th) * by, y0 + math.sin(th) * bx + math.cos(th) * by
    d = math.hypot(wx - gx, wy - gy)
    if d < 1.5:
        print("place", g.place_ids[i], "world", round(wx, 2), round(wy, 2), "d", round(d, 2), "visited", bool(g.visited[i]))
