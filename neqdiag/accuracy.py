"""Error against run time: the analytic scenes analysed over a sweep of resolutions and mappings.

For each scene of :mod:`neqdiag.synthetic` with a non-trivial exact answer
((b) theta_gradient, (c) shear, (d) hole), a fixed physical box is sampled
with a fixed number of particles (the pseudo-2D hole: a fixed in-plane box
one cube-shaped cell deep, so its count falls as 1/r) and analysed on
grids refined by r = 1, 2,
3, 4 (cells per axis x r, particles per cell / r^3), with 1 or more frames
(independent samples) and each mapping. Per run the table holds, per
criterion:

- ``error``: rms over cells with solids and frames of (measured - exact),
  both capped at the seed's cap of 10 (infinite -> 10), divided by the rms of
  the capped exact value at the same cells (exact = :meth:`Scene.truth` at
  the cell centres of that grid, analytic gradients);
- ``p_error``: |p - p_exact| with the threshold set at the 80th percentile of
  the exact values over the cells, so p_exact ~ 0.8 (the seed's 0.1 is not
  crossed in these smooth scenes, which would make p = 1 everywhere and its
  error uninformative); where the exact value is the same in every cell
  (I_s_vel of the shear) the threshold is 1.5 times it and p_exact = 1;
- ``wall_s``: wall time of :func:`neqdiag.pipeline.analyze_frames` without
  bootstrap (binning, gradients, criteria, noise floor), after a warm-up run
  that caches the mapping's noise calibration.

Errors fall with refinement while the O(h^2) stencil/smoothing bias
dominates and grow again once the sampling noise, ~ n_cells / sqrt(N per
cell), takes over: the minimum over r is where each method's error stops
falling.
"""

import os
import time

import numpy as np
import xarray as xr

from ._atomic import atomic_path
from .binning import METHODS
from .errors import NeqdiagError
from .pipeline import analyze_frames
from .synthetic import Hole, Shear, ThetaGradient

__all__ = ["SWEEP", "QUICK", "run_sweep", "write_tables", "plot_sweep", "recommend", "write_report", "accuracy"]

# scene -> (class, base cells, scene kwargs, criteria whose exact value is non-zero)
SCENES = {
    "theta_gradient": (ThetaGradient, (4, 2, 2), {"ratio": np.e**3}, ("I_s", "I_s_T", "Kn_gran")),
    "shear": (Shear, (2, 4, 2), {}, ("I_s", "I_s_vel", "Kn_vel")),
    "hole": (Hole, (4, 4, 1), {"depth": 0.6, "boost": 1.0}, ("I_s", "I_s_T", "Kn_frac", "Kn_gran")),
}
SWEEP = {"scenes": tuple(SCENES), "refine": (1, 2, 3, 4), "per_cell": (100, 800, 6400), "frames": (1, 3),
         "methods": tuple(METHODS)}
QUICK = {"scenes": ("theta_gradient",), "refine": (1, 2), "per_cell": (400,), "frames": (1,),
         "methods": tuple(METHODS)}
P_QUANTILE = 0.8
CAP = 10.0


def _scene(name, refine, per_cell):
    cls, base, kw, _ = SCENES[name]
    cells = tuple(c * refine if c > 1 else c for c in base)
    # same box at every refinement: cell volume / refine^3, hence particles per cell / refine^3.
    # Cells are cubes, so a single-cell axis (the pseudo-2D hole) keeps one cell whose depth
    # shrinks with the cells: there the particle count falls as 1 / refine (see the table).
    pc = per_cell / refine**3
    return cls(cells, pc, **kw)


def _capped(v):
    return np.where(np.isfinite(v), np.minimum(v, CAP), CAP)


def _errors(ds, truth, names):
    solids = ds["count"].values > 0
    out = {}
    for c in names:
        t = np.broadcast_to(truth[c].values, ds[c].shape)
        m = np.where(np.isnan(ds[c].values), CAP, ds[c].values)  # undefined with solids: capped (seed)
        mc, tc = _capped(m)[solids], _capped(t)[solids]
        err = np.sqrt(np.mean((mc - tc) ** 2) / np.mean(tc**2))
        tv = _capped(truth[c].values)
        thr = float(np.quantile(tv, P_QUANTILE))
        if np.ptp(tv) <= 1e-9 * abs(thr):  # uniform exact value: threshold 50 % above it
            thr *= 1.5
        p_exact = float(np.mean(tv <= thr))
        p = float(np.count_nonzero(mc <= thr) / mc.size)
        out[c] = (float(err), abs(p - p_exact), p, p_exact)
    return out


def _subset(snap, n):
    from .snapshot import Snapshot

    k = slice(0, min(n, snap.n_particles))
    return Snapshot(positions=snap.positions[k], velocities=snap.velocities[k], diameters=snap.diameters[k],
                    box=snap.box, periodic=snap.periodic)


def _timed(fn, *, repeats=3, enough=0.5):
    """Result of fn() and its best wall time over up to ``repeats`` calls (fewer once ``enough`` s pass)."""
    best, spent, out = np.inf, 0.0, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
        if spent >= enough:
            break
    return out, best


def run_sweep(spec=SWEEP, *, seed=0, progress=None):
    """Run the sweep; returns a list of row dicts (one per run and criterion)."""
    rows = []
    for name in spec["scenes"]:
        crits = SCENES[name][3]
        for per_cell in spec["per_cell"]:
            for r in spec["refine"]:
                sc = _scene(name, r, per_cell)
                truth = sc.truth(list(crits))
                for frames in spec["frames"]:
                    snaps = [sc.sample(seed=seed + 1000 * r + k) for k in range(frames)]
                    n_part = int(np.mean([s.n_particles for s in snaps]))
                    for method in spec["methods"]:
                        kw = dict(cells=sc.cells, restitution=sc.restitution, criteria=list(crits),
                                  method=method, bootstrap=0)
                        analyze_frames([_subset(snaps[0], 2000)], **kw)  # warm-up: caches the noise calibration
                        ds, wall = _timed(lambda: analyze_frames(snaps, **kw)[0])
                        for c, (err, perr, p, pex) in _errors(ds, truth, crits).items():
                            rows.append({"scene": name, "method": method, "refine": r,
                                         "cells": "x".join(map(str, sc.cells)), "n_cells": int(np.prod(sc.cells)),
                                         "per_cell": float(sc.per_cell), "per_cell_r1": float(per_cell),
                                         "particles": n_part,
                                         "frames": frames, "criterion": c, "error": err, "p_error": perr,
                                         "p": p, "p_exact": pex, "wall_s": wall})
                        if progress:
                            progress(f"{name} P/cell(r=1)={per_cell} r={r} frames={frames} {method}: "
                                     f"{wall:.3f} s")
    return rows


_COLUMNS = ("scene", "method", "refine", "cells", "n_cells", "per_cell", "per_cell_r1", "particles", "frames",
            "criterion",
            "error", "p_error", "p", "p_exact", "wall_s")
_UNITS = {"per_cell": "1", "per_cell_r1": "1", "particles": "1", "error": "1", "p_error": "1", "p": "1", "p_exact": "1",
          "wall_s": "s"}


def write_tables(rows, directory):
    """accuracy.csv and accuracy.nc (dim ``run``) in ``directory``; returns their paths."""
    os.makedirs(directory, exist_ok=True)
    csv_path = os.path.join(directory, "accuracy.csv")
    with atomic_path(csv_path, overwrite=True) as tmp, open(tmp, "w") as fh:
        fh.write(",".join(_COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in _COLUMNS) + "\n")
    data = {}
    for k in _COLUMNS:
        vals = np.array([r[k] for r in rows])
        data[k] = ("run", vals, {"units": _UNITS[k]} if k in _UNITS else {})
    ds = xr.Dataset(data)
    ds.attrs.update(title="neqdiag accuracy sweep: error of each criterion and of p against wall time",
                    error="rms(capped measured - capped exact) / rms(capped exact) over cells with solids",
                    p_error=f"|p - p_exact| at the threshold where p_exact = {P_QUANTILE}",
                    wall_s="analyze_frames without bootstrap, after a warm-up run")
    nc_path = os.path.join(directory, "accuracy.nc")
    enc = {k: {"zlib": True, "complevel": 4} for k in ds.data_vars if ds[k].dtype.kind in "fiu"}
    with atomic_path(nc_path, overwrite=True) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=enc)
    return csv_path, nc_path


def _median_by_run(rows, key):
    """Median over criteria of ``key`` per (scene, method, per_cell, refine, frames)."""
    groups = {}
    for r in rows:
        groups.setdefault((r["scene"], r["method"], r["per_cell_r1"], r["refine"], r["frames"]), []).append(r)
    out = []
    for (scene, method, pc0, refine, frames), rs in sorted(groups.items()):
        out.append({"scene": scene, "method": method, "per_cell_r1": pc0, "refine": refine, "frames": frames,
                    "cells": rs[0]["cells"], "per_cell": rs[0]["per_cell"],
                    key: float(np.median([x[key] for x in rs])), "wall_s": rs[0]["wall_s"]})
    return out


YMAX = 10.0  # errors above this (mostly one-particle cells capped at 10) are drawn at the top edge


def plot_sweep(rows, path):
    """Log-log error against wall time, one panel per method; returns the path.

    Lines: median over a scene's criteria, one line per scene and particle budget, refining the
    grid along the line (solid: 1 frame; dashed: the most frames). Errors above ``YMAX`` are drawn
    at ``YMAX`` with open markers.
    """
    from .plots import _plt

    plt = _plt()
    methods = sorted({r["method"] for r in rows}, key=list(METHODS).index)
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.8), sharex=True, sharey=True,
                             squeeze=False)
    markers = {"theta_gradient": "o", "shear": "s", "hole": "^"}
    med = _median_by_run(rows, "error")
    pcs = sorted({m["per_cell_r1"] for m in med})
    colours = {pc: f"C{i}" for i, pc in enumerate(pcs)}
    frame_set = sorted({m["frames"] for m in med})
    for ax, method in zip(axes[0], methods):
        for scene in markers:
            for pc in pcs:
                for frames in (frame_set[0], frame_set[-1]) if len(frame_set) > 1 else frame_set:
                    pts = [m for m in med if m["method"] == method and m["scene"] == scene
                           and m["per_cell_r1"] == pc and m["frames"] == frames]
                    if not pts:
                        continue
                    t = np.array([m["wall_s"] for m in pts])
                    e = np.array([m["error"] for m in pts])
                    style = dict(color=colours[pc], lw=1, ls="-" if frames == frame_set[0] else "--",
                                 alpha=1.0 if frames == frame_set[0] else 0.5)
                    ax.loglog(t, np.minimum(e, YMAX), **style)
                    ok = e <= YMAX
                    ax.loglog(t[ok], e[ok], markers[scene], color=colours[pc], ms=5, alpha=style["alpha"])
                    ax.loglog(t[~ok], np.full((~ok).sum(), YMAX), markers[scene], mfc="none",
                              color=colours[pc], ms=5, alpha=style["alpha"])
        ax.set_title(f"{method}", fontsize=9)
        ax.set_xlabel("wall time of the analysis [s]")
        ax.set_ylim(1e-2, YMAX * 1.5)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    axes[0][0].set_ylabel("relative rms error, median over criteria [-]")
    handles = [plt.Line2D([], [], color=colours[pc], marker="o", ls="-", label=f"{pc:g} particles/cell at r=1")
               for pc in pcs]
    handles += [plt.Line2D([], [], color="k", marker=mk, ls="", label=s) for s, mk in markers.items()
                if any(r["scene"] == s for r in rows)]
    if len(frame_set) > 1:
        handles += [plt.Line2D([], [], color="k", ls="--", label=f"{frame_set[-1]} frames")]
    handles += [plt.Line2D([], [], color="k", marker="o", mfc="none", ls="", label=f"error > {YMAX:g}")]
    axes[0][-1].legend(handles=handles, fontsize=6, loc="lower right")
    fig.suptitle("Error against run time; along each line the grid is refined r = "
                 + ", ".join(str(r) for r in sorted({m["refine"] for m in med})) + " at a fixed particle count",
                 fontsize=8)
    fig.tight_layout()
    with atomic_path(path, overwrite=True) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path


def _fmt_row(m, perr):
    return (f"| {m['scene']} | {m['method']} | {m['per_cell_r1']:g} | {m['refine']} | {m['cells']} | "
            f"{m['per_cell']:.3g} | {m['frames']} | {m['error']:.3g} | {perr:.3g} | {m['wall_s']:.3g} |")


def recommend(rows):
    """Lines of the recommendation, derived from the table (frames = 1 runs)."""
    med = [m for m in _median_by_run(rows, "error") if m["frames"] == min(r["frames"] for r in rows)]
    lines = []
    for scene in dict.fromkeys(m["scene"] for m in med):
        for pc in sorted({m["per_cell_r1"] for m in med if m["scene"] == scene}):
            best = {}
            for method in dict.fromkeys(m["method"] for m in med):
                pts = sorted((m for m in med if m["scene"] == scene and m["per_cell_r1"] == pc
                              and m["method"] == method), key=lambda m: m["refine"])
                if not pts:
                    continue
                k = int(np.argmin([m["error"] for m in pts]))
                if k == len(pts) - 1:
                    kind = "still falling at the finest grid: bias-limited, refine further"
                elif k == 0:
                    kind = (f"lowest on the coarsest grid: at r = {pts[1]['refine']} ({pts[1]['per_cell']:.3g} "
                            "particles per cell) the noise already outweighs the bias it removes")
                else:
                    kind = (f"stops falling beyond r = {pts[k]['refine']} ({pts[k]['per_cell']:.3g} particles "
                            "per cell): noise-limited below that count")
                best[method] = (pts[k], kind)
            top = min(best, key=lambda mt: best[mt][0]["error"])
            e_top = best[top][0]["error"]
            cheap = min((mt for mt in best if best[mt][0]["error"] <= 1.25 * e_top),
                        key=lambda mt: best[mt][0]["wall_s"])
            lines.append(f"- **{scene}, {pc:g} particles per cell at r = 1:** lowest error with `{top}` on "
                         f"{best[top][0]['cells']} cells ({best[top][0]['per_cell']:.3g} per cell): "
                         f"{e_top:.3g} in {best[top][0]['wall_s']:.3g} s"
                         + ("" if cheap == top else
                            f"; cheapest within 25 % of it: `{cheap}` on {best[cheap][0]['cells']} cells "
                            f"({best[cheap][0]['error']:.3g} in {best[cheap][0]['wall_s']:.3g} s)") + ".")
            for mt, (m, kind) in best.items():
                lines.append(f"  - `{mt}`: best {m['error']:.3g} at r = {m['refine']}; {kind}.")
    return lines


def _best(med, scene, pc, method):
    pts = [m for m in med if m["scene"] == scene and m["per_cell_r1"] == pc and m["method"] == method]
    return min(pts, key=lambda m: m["error"]) if pts else None


def budget_table(rows):
    """Markdown lines: best error and its wall time per method at the two largest particle budgets."""
    med = [m for m in _median_by_run(rows, "error") if m["frames"] == min(r["frames"] for r in rows)]
    pcs = sorted({m["per_cell_r1"] for m in med})[-2:]
    methods = list(dict.fromkeys(m["method"] for m in med))
    head = "| scene | particles per cell at r=1 | " + " | ".join(f"{mt}: error (grid, s)" for mt in methods) + " |"
    lines = [head, "|" + "---|" * (2 + len(methods))]
    for scene in dict.fromkeys(m["scene"] for m in med):
        for pc in pcs:
            cells = []
            for mt in methods:
                b = _best(med, scene, pc, mt)
                cells.append(f"{b['error']:.3g} ({b['cells']}, {b['wall_s']:.3g} s)" if b else "-")
            lines.append(f"| {scene} | {pc:g} | " + " | ".join(cells) + " |")
    return lines


def across_scenes(rows):
    """Markdown lines: per method, how often it was best and the particles per cell at its best grid."""
    med = [m for m in _median_by_run(rows, "error") if m["frames"] == min(r["frames"] for r in rows)]
    keys = sorted({(m["scene"], m["per_cell_r1"]) for m in med})
    methods = list(dict.fromkeys(m["method"] for m in med))
    wins = dict.fromkeys(methods, 0)
    counts = {mt: [] for mt in methods}
    for scene, pc in keys:
        best = {mt: _best(med, scene, pc, mt) for mt in methods}
        wins[min(best, key=lambda mt: best[mt]["error"])] += 1
        for mt in methods:
            counts[mt].append(best[mt]["per_cell"])
    lines = [f"- `{mt}`: lowest error in {wins[mt]} of {len(keys)} scene x budget cases; its best grid held "
             f"{min(counts[mt]):.3g}-{max(counts[mt]):.3g} particles per cell (median {np.median(counts[mt]):.3g})."
             for mt in methods]
    top = max(wins, key=wins.get)
    fewest = {mt: min(counts[mt]) for mt in methods}
    lines += ["", f"In short: `{top}` gave the lowest error most often. No method's best grid held fewer than "
              f"{min(fewest.values()):.3g} particles per cell ("
              + ", ".join(f"`{mt}` {fewest[mt]:.3g}" for mt in methods)
              + "): with fewer particles per cell, use coarser cells, not finer ones."]
    frames = sorted({r["frames"] for r in rows})
    if len(frames) > 1:
        pe = {f: np.median([r["p_error"] for r in rows if r["frames"] == f and r["per_cell"] >= 50]) for f in frames}
        lines[-1] += (f" More frames do not replace particles per cell: the median p error (grids with >= 50 "
                      f"particles per cell) is {pe[frames[0]]:.3g} with {frames[0]} frame(s) and "
                      f"{pe[frames[-1]]:.3g} with {frames[-1]}, because it is mostly the noise bias, not scatter.")
    return lines


def write_report(rows, path, *, figure, tables, command, machine):
    """docs/accuracy.md: how it was made, the figure, the table and the recommendation."""
    perr = {}
    for m in _median_by_run(rows, "p_error"):
        perr[(m["scene"], m["method"], m["per_cell_r1"], m["refine"], m["frames"])] = m["p_error"]
    med = _median_by_run(rows, "error")
    rel = os.path.relpath(figure, os.path.dirname(os.path.abspath(path)))
    text = [
        "# Accuracy: error against run time for the three mappings",
        "",
        "Generated by `" + command + "` (" + machine + "); do not edit by hand, rerun the command.",
        "Tables: " + ", ".join(f"`{os.path.relpath(t, os.path.dirname(os.path.abspath(path)))}`" for t in tables)
        + " (one row per run and criterion).",
        "",
        "## What was run",
        "",
        "The analytic scenes of `neqdiag.synthetic` with a non-zero exact answer: (b) `theta_gradient`",
        "(theta = theta0 exp(a x), bounded in x), (c) `shear` (u_x = gamma_dot y, bounded in y) and (d) `hole`",
        "(a smooth low-eps_s, hot region; pseudo-2D). Each box is fixed and holds a fixed number of",
        "particles, except the pseudo-2D hole's: its box is one cube-shaped cell deep, so its count falls",
        "as 1/r (column `particles` of the csv: its rows compare resolutions at unequal budgets); the grid is refined",
        "by r = 1, 2, 3, 4 along the axes with more than one cell, so the particles per cell fall as r^-3",
        "(column *N/cell*). Each run is analysed with `analyze_frames`",
        "(no bootstrap). *error*: rms over cells and frames of (measured - exact) / rms(exact), values",
        "capped at 10 as in the seed, exact = analytic gradients at the cell centres; the median over the",
        "scene's criteria is shown. *p error*: |p - p_exact| at the threshold where p_exact = 0.8 (1.5 times",
        "the exact value where that is uniform, p_exact = 1). *wall*: best of up to three runs of",
        "`analyze_frames` on this machine, which other jobs share: differences under about 2x are not",
        "significant.",
        "",
        f"![error against run time]({rel})",
        "",
        "## Recommendation (derived from the table below)",
        "",
        "Per scene and particle budget: the method and grid with the lowest error, the cheapest one within",
        "25 % of it, and where each method's error stops falling as the cells shrink (beyond that the",
        "sampling noise, growing like (cells per axis) / sqrt(particles per cell), outweighs the O(h^2)",
        "stencil and smoothing bias).",
        "",
        "Across the scenes (1 frame):",
        "",
        *across_scenes(rows),
        "",
        "Per scene and budget:",
        "",
        *recommend(rows),
        "",
        "## Error and run time at the two largest particle budgets (best grid per method, 1 frame)",
        "",
        *budget_table(rows),
        "",
        "How to read it for a DEM run: the noise term depends on the particles per cell, the bias term on the",
        "cell size relative to the length scale of the flow. The mappings differ in how much they average:",
        "the noise-variance factors kappa of `neqdiag.noise.calibrate` (1 = independent cells, centre",
        "binning) for cubic cells of 3 d_p are " + _kappa_line() + ".",
        "The Gaussian kernel (default width h/2) trades that noise reduction for smoothing over ~h, and the",
        "volume mapping mostly costs time. In a run, check the `below_noise_floor` fraction of the summary:",
        "where it is large, the cells are too small for the particle count. Errors above 1 come from cells",
        "with fewer than two particles (criteria infinite, capped at 10, against exact values of 1e-3-1e-1).",
        "At free surfaces the volume and Gaussian mappings give fractional counts to cells next to the",
        "particles, which then count as cells with solids: p is a fraction of those cells, so its denominator",
        "differs between mappings and p may move either way (the cells gained may come out valid or capped);",
        "compare p across mappings with that in mind, by running the same analysis with each --method.",
        "",
        "## Table (median over criteria)",
        "",
        "| scene | method | N/cell at r=1 | r | cells | N/cell | frames | error | p error | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *[_fmt_row(m, perr[(m["scene"], m["method"], m["per_cell_r1"], m["refine"], m["frames"])]) for m in med],
        "",
    ]
    with atomic_path(path, overwrite=True) as tmp, open(tmp, "w") as fh:
        fh.write("\n".join(text))
    return path


def _kappa_line():
    from .noise import calibrate

    parts = []
    for method in METHODS:
        k = calibrate(method, (3e-3, 3e-3, 3e-3), (True, True, True), d_p=1e-3)
        parts.append(f"{method} {k['theta']:.2f} (theta), {k['u']:.2f} (u), {k['eps_s']:.2f} (eps_s)")
    return "; ".join(parts)


def _machine():
    import platform

    return (f"{platform.machine()}, {os.cpu_count()} CPU(s), Python {platform.python_version()}, "
            f"numpy {np.__version__}")


def accuracy(directory, *, quick=False, report=None, seed=0, progress=None,
             command="neqdiag accuracy -o docs/accuracy --report docs/accuracy.md"):
    """Run the sweep (``QUICK`` or ``SWEEP``) and write the tables, the figure and, optionally, the report.

    Returns a dict of the written paths and the number of runs.
    """
    spec = QUICK if quick else SWEEP
    rows = run_sweep(spec, seed=seed, progress=progress)
    if not rows:
        raise NeqdiagError("the accuracy sweep produced no runs")
    csv_path, nc_path = write_tables(rows, directory)
    fig = plot_sweep(rows, os.path.join(directory, "accuracy.png"))
    out = {"csv": csv_path, "netcdf": nc_path, "figure": fig, "rows": len(rows)}
    if report:
        out["report"] = write_report(rows, report, figure=fig, tables=(csv_path, nc_path), command=command,
                                     machine=_machine())
    return out
