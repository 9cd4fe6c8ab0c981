import math, sys
import numpy as np
from benchmarks.recognition import Rig, route
from services.perception.config import PerceptionConfig
from services.perception.looks import LookLog
from services.simulator.core import Simulator
world = "warehouse_mini"
gx, gy, gyaw = -0.2, 7.9, 2.08
cfg = PerceptionConfig()
sim = Simulator.from_world(world, seed=0)
rig = Rig(sim, cfg)
rng = np.random.default_rng(1)
kind = sys.argv[1] if len(sys.argv) > 1 else "panorama"
step = float(sys.argv[2]) if len(sys.argv) > 2 else 0.3
pic = rig.pictures(gx, gy, gyaw)[kind]
base = [(x, y) for x, y in route(sim.world, 0.8, rng) if math.hypot(x - gx, y - gy) > 0.5]
def fresh_log():
    log = LookLog(cfg.looks, cfg.views, height_px=cfg.panorama.height_px, width_px=cfg.panorama.width_px)
    for k, (x, y) in enumerate(base):
        g, l = rig.look(x, y, float(rng.uniform(-math.pi, math.pi)))
        log.add(k, g, l, place_id=k, xy=(x, y))
    return log
import copy
log0 = fresh_log()
print("base looks", len(base), "nearest", min(math.hypot(x-gx,y-gy) for x,y in base))
m = log0.match(pic, kind=kind)
print("top", [(round(c.probability,2), round(c.score,2), round(math.hypot(log0.xy[c.index][0]-gx, log0.xy[c.index][1]-gy),2)) for c in m[:5]])
def look_at(log, x, y, n):
    g, l = rig.look(x, y, float(rng.uniform(-math.pi, math.pi)))
    i = log.add(1000 + n, g, l, place_id=1000 + n, xy=(x, y))
    return log.compare(pic, i, kind=kind, rivals=log.match(pic, kind=kind))
for a0 in range(0, 8):
    log = copy.deepcopy(log0)
    a = a0 * math.pi / 4 + 0.3
    x, y = gx + 0.6 * math.cos(a), gy + 0.6 * math.sin(a)
    if not sim.world.is_free(x, y) or sim.world.clearance_m(x, y) < 0.2:
        continue
    n = 0
    r = look_at(log, x, y, n); best = (r.score, x, y, r.probability)
    tried = [(x, y)]
    trace = [(round(r.probability, 2), round(math.hypot(x-gx, y-gy), 2))]
    while best[3] < 0.8 and n < 20:
        moved = False
        for k in range(8):
            b = k * math.pi / 4
            px, py = best[1] + step * math.cos(b), best[2] + step * math.sin(b)
            if any(math.hypot(px-tx, py-ty) < step*0.5 for tx, ty in tried):
                continue
            if not sim.world.is_free(px, py) or sim.world.clearance_m(px, py) < 0.2:
                continue
            n += 1
            r = look_at(log, px, py, n); tried.append((px, py))
            trace.append((round(r.probability, 2), round(math.hypot(px-gx, py-gy), 2)))
            if r.score > best[0]:
                best = (r.score, px, py, r.probability); moved = True
                break
        if not moved:
            break
    print(f"start angle {a:.2f}: {n} probes, end p {best[3]:.2f} at {math.hypot(best[1]-gx, best[2]-gy):.2f} m; {trace}")
