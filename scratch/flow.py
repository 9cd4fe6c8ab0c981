import math, sys
import numpy as np
from benchmarks.recognition import Rig, free_pose
from services.perception.config import PerceptionConfig
from services.perception.panorama import project_rig_lab, project_rig
from services.simulator.core import Simulator
world = sys.argv[1] if len(sys.argv) > 1 else "warehouse_mini"
cfg = PerceptionConfig()
sim = Simulator.from_world(world, seed=0)
rig = Rig(sim, cfg)
W = cfg.panorama.width_px
def pano(x, y, yaw):
    sim.teleport(x, y, yaw)
    imgs = sim.camera_images()
    return project_rig_lab(imgs, rig.cameras, config=cfg.panorama, yaw_rad=yaw).astype(np.float32)
def local_shifts(pic, look, win=16, stride=8, smax=14):
    # pic, look: (H, W, 3) world aligned; returns theta (rad) and shift (rad) of pic relative to look
    out = []
    for c0 in range(0, W, stride):
        cols = (np.arange(c0, c0 + win)) % W
        p = pic[:, cols]
        if p.std() < 2: continue
        errs = []
        for s in range(-smax, smax + 1):
            l = look[:, (cols - s) % W]
            errs.append(np.mean((p - l) ** 2))
        errs = np.array(errs)
        k = int(np.argmin(errs))
        second = np.partition(errs, 3)[3]
        out.append(((c0 + win / 2) * 2 * math.pi / W, (k - smax) * 2 * math.pi / W, errs[k], p.std()))
    return out
def fit(sh):
    th = np.array([a for a, *_ in sh]); s = np.array([b for _, b, *_ in sh])
    best = None
    for al in np.linspace(-math.pi, math.pi, 144, endpoint=False):
        basis = np.sin(th - al)
        for A in np.linspace(0, 0.5, 26):
            for c in np.linspace(-0.1, 0.1, 11):
                e = np.sum(np.minimum(np.abs(s - A * basis - c), 0.15))
                if best is None or e < best[0]:
                    best = (e, al, A, c)
    return best
rng = np.random.default_rng(3)
errs = []
for trial in range(int(sys.argv[2]) if len(sys.argv) > 2 else 12):
    x, y, _ = free_pose(sim.world, rng, clearance_m=0.35)
    d = rng.uniform(0.3, 0.9); a = rng.uniform(-math.pi, math.pi)
    px, py = x + d * math.cos(a), y + d * math.sin(a)
    if not sim.world.is_free(px, py) or sim.world.clearance_m(px, py) < 0.3:
        continue
    look = pano(x, y, rng.uniform(-3, 3))
    pic = pano(px, py, rng.uniform(-3, 3))
    sh = local_shifts(pic, look)
    e, al, A, c = fit(sh)
    # the direction from look to picture is a (world); fitted al
    err = math.degrees(abs(math.remainder(al - a, 2 * math.pi)))
    errs.append(err)
    print(f"d {d:.2f} true dir {math.degrees(a):6.1f} fitted {math.degrees(al):6.1f} err {err:5.1f} A {A:.2f} c {c:.2f} n {len(sh)}")
print("median err", np.median(errs), "within 45:", np.mean(np.array(errs) < 45))
