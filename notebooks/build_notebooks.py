"""Write the notebooks of this folder from the cells below (run: python notebooks/build_notebooks.py).

The .ipynb files are committed without outputs; tests/test_notebooks.py executes them top to bottom.
"""

import os

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = os.path.dirname(os.path.abspath(__file__))

QUICKSTART = [
    ("md", """# neqdiag quick start: a vibrated bed from LIGGGHTS

The bundled dump `data/bed/dump.bed.liggghts` holds 8 frames of a vertically vibrated pseudo-2D bed of
3000 smooth spheres (d_p = 1 mm, e = 0.9; see `data/bed/README.md`). We bin it on cells of 3 d_p with one
cell over the depth, as seed 002 does, evaluate I_s and the three Knudsen numbers, and draw the seed's
figures."""),
    ("code", """import os
import matplotlib.pyplot as plt
import numpy as np
from neqdiag.pipeline import analyze
from neqdiag import plots

DUMP = os.path.join("..", "data", "bed", "dump.bed.liggghts")
ds, summary = analyze(DUMP, cells=(20, 1, 8), restitution=0.9, bounds=(0, 0.06, 0, 0.006, 0, 0.024))
{k: v["p"] for k, v in summary["criteria"].items()}"""),
    ("md", "Fig. 1a, b: maps of the solid fraction and of I_s in the last frame (log colour scale for I_s)."),
    ("code", """fig, axes = plt.subplots(2, 1, figsize=(6.5, 5.5))
plots.plot_map(ds, "eps_s", ax=axes[0])
plots.plot_map(ds, "I_s", ax=axes[1])
fig.tight_layout()"""),
    ("md", "Fig. 1c: I_s against eps_s over all frames, coloured by the number of cells."),
    ("code", "plots.plot_criterion_vs_eps(ds, \"I_s\");"),
    ("md", """Fig. 2a-d: the shares of the three parts of I_s, and their proportions as a function of I_s.
As in the seed, the inelastic part dominates the smallest I_s and the temperature-gradient part
the largest."""),
    ("code", """fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.5))
plots.plot_share_maps(ds, axes=axes)
fig.tight_layout()
plots.plot_shares_vs_I_s(ds);"""),
    ("md", "Fig. 3: PDFs of the four criteria with the validity fraction p (cells <= 0.1 over cells with solids)."),
    ("code", """plots.plot_pdfs(summary)
counts = summary["criteria"]["I_s"]["counts"]
assert 0 < summary["criteria"]["I_s"]["p"] < 1
counts"""),
]

VALIDATION = [
    ("md", """# Validation scenes on a real DEM engine

`neqdiag.scenes` writes an input script, runs it on LAMMPS (the PyPI wheel, `pip install "neqdiag[dem]"`)
or LIGGGHTS, and leaves the dump with a `scene.json`. The checks of `neqdiag.scenes.validate` compare
what neqdiag measures with kinetic theory; `python -m neqdiag.scenes.validate --full` writes
`docs/validation.md`. This notebook runs small versions (about a minute)."""),
    ("code", """import tempfile
import matplotlib.pyplot as plt
import numpy as np
from neqdiag.scenes import validate
from neqdiag.scenes.kinetic import shear_temperature_ratio

work = tempfile.mkdtemp(prefix="neqdiag-scenes-")

def show(rows):
    for r in rows:
        print(f"{r['quantity'][:62]:62s} measured {r['measured']:.4g}  predicted {r['predicted']:.4g}  "
              f"pass {r['passed']}")"""),
    ("md", "## Two-particle collision: the damping set from e gives e back"),
    ("code", """rows, meta = validate.check_collision(work, engine="lammps")
show(rows)
meta["contact"]"""),
    ("md", """## Homogeneous cooling: Haff's law, and I_s = I_s_e at the noise floor

No gravity, no walls, a periodic cube. theta(t) = theta_0 / (1 + t/t_0)^2 with t_0 fitted and compared
with Enskog; before clusters form (t <= t_0) the gradient parts of I_s are only sampling noise."""),
    ("code", """rows, info = validate.check_hcs(work, engine="lammps", n_particles=1500, eps_s=0.15, frames=10, duration=4.0)
show(rows)
t = info["times"]
fig, ax = plt.subplots(figsize=(5, 3.5))
ax.loglog(1 + t / info["t0_fit"], info["theta"], "o", label="LAMMPS")
tt = np.linspace(0, t[-1], 100)
ax.loglog(1 + tt / info["t0_fit"], info["theta0_fit"] / (1 + tt / info["t0_fit"]) ** 2, label="Haff fit")
ax.set_xlabel("1 + t / t_0 [-]"); ax.set_ylabel("theta [m^2/s^2]"); ax.legend();"""),
    ("md", """## Simple shear with Lees-Edwards boundaries (LAMMPS `fix deform ... remap v`)

Seed 001 eq. 14 predicts theta/(d gamma_dot)^2; neqdiag's I_s_vel / I_s_e follows from it, and Kn_vel
is flagged on the plane where the mean velocity vanishes."""),
    ("code", """rows, runs = validate.check_shear(work, runs=[{"n_particles": 800, "eps_s": 0.2, "strain": 14.0, "frames": 7}])
show(rows)
ds = runs[0]["ds"]
fig, axes = plt.subplots(1, 2, figsize=(8, 3.5))
axes[0].plot(ds["u_x"].mean(("frame", "x", "z")), ds["y"], "o-")
axes[0].set_xlabel("u_x [m/s]"); axes[0].set_ylabel("y [m]")
axes[1].semilogx(ds["Kn_vel"].median(("frame", "x", "z")), ds["y"], "o-")
axes[1].axvline(0.1, color="k", ls=":")
axes[1].set_xlabel("Kn_vel [-]")
fig.tight_layout()"""),
    ("md", "## Vibrated bed: heterogeneous fields and p < 1"),
    ("code", """rows, info = validate.check_bed(work, engine="lammps", n_particles=1000, width=30, warmup=0.25, frames=4)
show(rows)
from neqdiag import plots
plots.plot_pdfs(info["summary"]);"""),
]

WALKTHROUGH = [
    ("md", """# The criteria on synthetic scenes with exact answers

`neqdiag.synthetic` samples particles from analytic fields (solid fraction, temperature, mean velocity)
and knows the exact criteria. We bin samples, evaluate the criteria and compare with the truth and with
the sampling-noise floor."""),
    ("code", """import matplotlib.pyplot as plt
import numpy as np
from neqdiag.pipeline import analyze_frames
from neqdiag.synthetic import make_scene
from neqdiag.noise import noise_floor"""),
    ("md", """## 1. Equilibrium: I_s = I_s_e, and what noise adds

A uniform Maxwellian gas has no gradients, so the true I_s_T and I_s_vel vanish. A finite sample measures
positive values; `neqdiag.noise.noise_floor` predicts them to leading order in 1/N."""),
    ("code", """sc = make_scene("uniform", (6, 6, 6), 40, eps_s=0.2, theta=1e-2, d_p=1e-3)
ds, summary = analyze_frames([sc.sample(seed=k) for k in range(4)], cells=sc.cells, restitution=0.9,
                             criteria="I_s", bounds=np.ravel(sc.grid.bounds))
floor = noise_floor(ds, ds["g0"].values)
for part in ("I_s_T", "I_s_vel"):
    print(part, "measured", float(ds[part].mean()), "noise floor", float(np.nanmean(floor[part])))
print("I_s_e", float(ds["I_s_e"].mean()), "exact", float(sc.truth()["I_s_e"].mean()))
from neqdiag import plots
plots.plot_pdfs(summary, names=("I_s", "Kn_frac", "Kn_gran"));  # Kn_vel is undefined without drift"""),
    ("md", """## 2. A temperature gradient: I_s_T is known cell by cell

theta = theta_0 exp(a x) at uniform eps_s: |grad ln theta| = a everywhere."""),
    ("code", """sc = make_scene("theta_gradient", (16, 4, 4), 200, eps_s=0.2, theta=1e-2, d_p=1e-3)
truth = sc.truth()
ds, _ = analyze_frames([sc.sample(seed=k) for k in range(3)], cells=sc.cells, restitution=0.9,
                       criteria="I_s", bounds=np.ravel(sc.grid.bounds))
floor = np.nanmean(noise_floor(ds, ds["g0"].values)["I_s_T"], axis=(0, 2, 3))
measured = ds["I_s_T"].mean(("frame", "y", "z")).values
exact = truth["I_s_T"].mean(("y", "z")).values
fig, ax = plt.subplots(figsize=(5, 3.5))
ax.semilogy(ds["x"], measured, "o", label="measured")
ax.semilogy(truth["x"], exact, "-", label="exact")
ax.semilogy(truth["x"], exact + floor, "--", label="exact + noise floor")
ax.set_xlabel("x [m]"); ax.set_ylabel("I_s_T [-]"); ax.legend()
# the sample measures the exact value plus its noise floor; edge cells use one-sided differences
print("interior cells, measured / (exact + floor) - 1:", float(np.mean(measured[1:-1] / (exact + floor)[1:-1] - 1)))"""),
    ("md", """## 3. Linear shear: I_s_vel, and Kn_vel where the velocity vanishes

Only W2 = gamma_dot^2 is non-zero. Kn_vel = d_p |grad u| / (6 sqrt 2 g0 eps_s |u|) grows without bound
towards the plane u = 0: it is not Galilean invariant, and neqdiag reports and flags it there."""),
    ("code", """sc = make_scene("shear", (4, 9, 4), 100, eps_s=0.2, theta=1e-2, d_p=1e-3)
truth = sc.truth()
ds, summary = analyze_frames([sc.sample(seed=k) for k in range(3)], cells=sc.cells, restitution=0.9,
                             bounds=np.ravel(sc.grid.bounds))
fig, ax = plt.subplots(figsize=(5, 3.5))
ax.semilogx(ds["Kn_vel"].median(("frame", "x", "z")), ds["y"], "o", label="measured")
ax.semilogx(truth["Kn_vel"].mean(("x", "z")).where(np.isfinite(truth["Kn_vel"].mean(("x", "z")))), truth["y"], "-", label="exact")
ax.axvline(0.1, color="k", ls=":"); ax.set_xlabel("Kn_vel [-]"); ax.set_ylabel("y [m]"); ax.legend()
print({k: v["p"] for k, v in summary["criteria"].items()})"""),
]


def build(cells):
    nb = new_notebook()
    nb.cells = [new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nb


def main():
    for name, cells in (("quickstart", QUICKSTART), ("validation_scenes", VALIDATION),
                        ("criteria_walkthrough", WALKTHROUGH)):
        nbformat.write(build(cells), os.path.join(HERE, f"{name}.ipynb"))


if __name__ == "__main__":
    main()
