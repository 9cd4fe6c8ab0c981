import math, sys
import numpy as np
from benchmarks.recognition import Rig
from services.perception.config import PerceptionConfig
from services.perception.looks import LookLog
from services.simulator.core import Simulator
world = sys.argv[1] if len(sys.argv) > 1 else "warehouse_mini"
gx, gy, gyaw = (float(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "-0.2,7.9,2.08").split(","))
cfg = PerceptionConfig()
sim = Simulator.from_world(world, seed=0)
rig = Rig(sim, cfg)
pics = rig.pictures(gx, gy, gyaw)
rng = np.random.default_rng(1)
log = LookLog(cfg.looks, cfg.views, height_px=cfg.panorama.height_px, width_px=cfg.panorama.width_px)
pts = []
for d in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.3):
    for k in range(8):
        a = k * math.pi / 4
        x, y = gx + d * math.cos(a), gy + d * math.sin(a)
        if not sim.world.is_free(x, y) or sim.world.clearance_m(x, y) < 0.2:
            continue
        g, l = rig.look(x, y, float(rng.uniform(-math.pi, math.pi)))
        log.add(len(pts), g, l, place_id=len(pts), xy=(x, y))
        pts.append((d, k, x, y))
for kind, pic in pics.items():
    s = log.scores(pic)
    print(kind)
    for d in sorted({p[0] for p in pts}):
        sel = [s[i] for i, p in enumerate(pts) if p[0] == d]
        print(f"  d {d:.1f}: score mean {np.mean(sel):.3f} min {np.min(sel):.3f} max {np.max(sel):.3f}  n {len(sel)}  "
              f"p(gap .1) {[round(1/(1+math.exp(-(sum(c*f for c,f in zip(log.coefficients(kind),(1,v,0.1)))))),2) for v in (np.min(sel),np.max(sel))]}")
