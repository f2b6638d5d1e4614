"""Write notebooks/structures.ipynb (run: python notebooks/build_structures.py).

Committed without outputs, like the other notebooks; tests/test_notebooks.py executes it.
"""

import os

import nbformat as nbf

nb = nbf.v4.new_notebook()
md, code = nbf.v4.new_markdown_cell, nbf.v4.new_code_cell
nb.cells = [
    md("""# Criteria conditioned on structures: bubbles, their edges, the emulsion and the freeboard

Seed 002 claims that I_s stays small in the emulsion and even at bubble boundaries, and is large only at bubble
centres. This notebook measures that on a real DEM run instead of reading it off a colour map:
`--structures bubbles` classifies every cell of every frame and pools p, the category counts, the PDFs and the
shares of the three parts of I_s per class; it also gives the bubble statistics against height of seed 003
(Fig. 6).

The run is `data/bubbling/` (LIGGGHTS-PUBLIC 3.8.0, a deep pseudo-2D vibrated bed of 10000 smooth 1 mm spheres,
e = 0.9; see its README). The notebook is self-contained and runs top to bottom in well under a minute."""),
    code("""import os
import numpy as np
import matplotlib.pyplot as plt
%matplotlib inline

from neqdiag.pipeline import analyze
from neqdiag.plots_structures import plot_class_map, plot_class_pdfs, plot_bubble_stats, plot_shares_by_class

# the repository root: this notebook lives in notebooks/
ROOT = os.path.abspath("..") if os.path.isdir("../data") else os.path.abspath(".")
DUMP = os.path.join(ROOT, "data", "bubbling", "dump.bubbling.liggghts.gz")"""),
    md("""## Analyse the run with structures

3 mm cells (3 d_p, as in the seed's pseudo-2D grid), one cell over the 3 mm depth. A cell is dilute when its
gas fraction 1 - eps_s exceeds 0.8; bubbles are dilute regions enclosed by the bed, not open to the freeboard and
not cutting every column (those are the gaps under the bed in flight, counted as *layers*)."""),
    code("""ds, summary = analyze(DUMP, cells=(20, 1, 52), restitution=0.9, structures="bubbles")
st = summary["structures"]
print(f"{summary['frames']} frames x {summary['cells_per_frame']} cells; labelling {st['labelling']}")
print("bubbles per frame:", st["bubbles"]["per_frame"], " layers:", st["layers"])
print("freeboard: {particles} particles ({particle_share:.1%} of all), {cells_with_solids} cells with solids".format(**st["freeboard"]))"""),
    md("## The class map of one frame (with the bed surface and the bubbles numbered)"),
    code("""k = int(np.argmax(st["bubbles"]["per_frame"]))  # the frame with the most bubbles
fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))
plot_class_map(ds, frame=k, ax=axes[0])
e = ds["eps_s"].isel(frame=k, y=0)
m = axes[1].pcolormesh(ds.x, ds.z, e.T, shading="nearest", cmap="viridis")
fig.colorbar(m, ax=axes[1]).set_label("eps_s [-]")
axes[1].set_aspect("equal"); axes[1].set_xlabel("x [m]"); axes[1].set_ylabel("z [m]")
axes[1].set_title(f"solid fraction, frame {k}", fontsize=8)
fig.tight_layout()"""),
    md("## p per class, pooled over frames"),
    code("""names = list(summary["criteria"])
classes = list(summary["criteria"]["I_s"]["by_class"])
print(f"{'class':16s}{'cells':>8s}" + "".join(f"{n:>10s}" for n in names))
for c in classes:
    row = summary["criteria"]["I_s"]["by_class"][c]["counts"]
    n = row["valid"] + row["between"] + row["capped"]
    ps = [summary["criteria"][name]["by_class"][c]["p"] for name in names]
    print(f"{c:16s}{n:8d}" + "".join(f"{p:10.3f}" if p is not None else f"{'-':>10s}" for p in ps))
print(f"{'all':16s}{'':8s}" + "".join(f"{summary['criteria'][n]['p']:10.3f}" for n in names))"""),
    md("## PDFs of the criteria per class"),
    code("""fig, axes = plt.subplots(2, 2, figsize=(10, 7))
for ax, name in zip(axes.ravel(), ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]):
    plot_class_pdfs(summary, name, ax=ax)
fig.tight_layout()"""),
    md("""## Which part of I_s dominates, per class (seed 002 Fig. 2d split by class)

Mean share of I_s_T (red), I_s_vel (blue) and I_s_e (grey) over the cells of each I_s bin."""),
    code("""shown = [c for c in classes if c != "empty"]
fig, axes = plt.subplots(1, len(shown), figsize=(3.6 * len(shown), 3.2))
for ax, c in zip(axes, shown):
    plot_shares_by_class(summary, c, ax=ax)
fig.tight_layout()
for c in shown:
    ms = st["I_s_shares"][c]["mean_share"]
    if ms["I_s_T"] is not None:
        print(f"{c:16s}" + "  ".join(f"{p} {v:.2f}" for p, v in ms.items()))"""),
    md("## Bubble statistics against height, pooled over frames (as in seed 003 Fig. 6)"),
    code("""fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), sharey=True)
plot_bubble_stats(summary, axes=axes)
fig.tight_layout()
for b in st["bubbles"]["list"]:
    print("frame {frame:2d}: {cells:3d} cells, D_e = {:.1f} mm at z = {:.1f} mm".format(
        1e3 * b["d_eq_m"], 1e3 * b["centroid_height_m"], **b))"""),
    md("""## A check with a known answer

A constructed pseudo-2-D bed (1 mm cells, emulsion eps_s = 0.5 below 60 mm) with three circular voids of
known diameter: the labelling returns them with D_e within one cell."""),
    code("""from neqdiag.structures import find_structures

h = 1e-3
x, z = np.meshgrid((np.arange(60) + 0.5) * h, (np.arange(90) + 0.5) * h, indexing="ij")
eps = np.where(z < 0.060, 0.5, 0.0)
truth = [(0.0153, 0.0207, 0.010), (0.0402, 0.0354, 0.014), (0.0281, 0.0483, 0.008)]
for cx, cz, d in truth:
    eps[(x - cx) ** 2 + (z - cz) ** 2 < (d / 2) ** 2] = 0.05
s = find_structures(eps[:, None, :], np.where(eps > 0, 10, 0)[:, None, :], [h, h, h])
for b, (cx, cz, d) in zip(sorted(s.bubbles, key=lambda b: b["centroid_height_m"]), sorted(truth, key=lambda t: t[1])):
    print(f"true D = {1e3*d:4.1f} mm at z = {1e3*cz:4.1f} mm;  found D_e = {1e3*b['d_eq_m']:5.2f} mm at z = {1e3*b['centroid_height_m']:5.2f} mm")"""),
]
nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nbf.write(nb, os.path.join(os.path.dirname(os.path.abspath(__file__)), "structures.ipynb"))
