"""Figure of the redesigned wall's reading curves (one seed): curves_seed0.png."""
import sys; sys.path[:0] = ['/work/research13', '/work/main']
import numpy as np, matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
import reliefwall; reliefwall.install()
from smcbench.spec import resolve
from smcbench.dataset import in_memory
for extra, tag in [({}, "default"), ({"relief_scale": 0.3}, "scale0.3")]:
    ds = in_memory(resolve("wall", extra), 0)
    setup = ds.truth("train").setup
    th = np.linspace(-np.pi/4, np.pi/4, 400)
    c = ds.world.curves(setup, th)
    tr = ds.observations("train"); w = ds.truth("train").steps["wall"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    ax[0].plot(th, c); ax[0].set_title(f"reading curves ({tag})"); ax[0].set_xlabel("theta")
    sel = np.arange(0, len(tr), 10)
    ax[1].scatter(tr.motor[sel, 0], tr.sensor[sel, 0], c=w[sel], s=0.3, cmap="tab20")
    ax[1].set_title("train readings, coloured by wall")
    fig.savefig(f"/work/research13/curves_{tag}.png", dpi=80)
