"""Validation of neqdiag on real DEM runs against kinetic theory; writes docs/validation.md.

    python -m neqdiag.scenes.validate --quick -o docs/validation.md   # CI sizes, about a minute
    python -m neqdiag.scenes.validate --full -o docs/validation.md    # larger samples, minutes

Every check returns rows (scene, quantity, measured, predicted, difference,
standard error, sample size, tolerance, pass) so that the tests and the
document use the same numbers. The engine is LAMMPS by default (the PyPI
wheel, the one CI installs); the shear scene always runs on LAMMPS.
"""

import argparse
import datetime
import os
import platform
import sys
import time

import numpy as np

from .._atomic import atomic_path
from ..closures import radial_distribution
from ..io import iter_frames
from ..noise import noise_floor
from ..pipeline import analyze, analyze_frames
from ..synthetic import Uniform
from .kinetic import fit_haff, shear_entropy_ratio, shear_temperature_ratio
from .runner import run_scene
from .setup import haff_time_enskog

__all__ = ["QUICK", "FULL", "check_collision", "check_hcs", "check_bundled_hcs", "check_shear", "check_bed", "run_validation",
           "write_report"]

QUICK = {
    "collision": {},
    # e = 0.95 and 0.98 keep each cube below the vortex critical length (L/L_c = 0.69 and 0.70, see check_hcs)
    "hcs": {"n_particles": 2000, "eps_s": 0.15, "frames": 12, "duration": 4.0, "restitution": 0.95},
    "shear": [{"n_particles": 1000, "eps_s": 0.2, "strain": 20.0}, {"n_particles": 1000, "eps_s": 0.3, "strain": 20.0}],
    "bed": {"n_particles": 1500, "width": 30},
}
FULL = {
    "collision": {},
    "hcs": {"n_particles": 8000, "eps_s": 0.15, "frames": 16, "duration": 6.0, "restitution": 0.98},
    "shear": [{"n_particles": 4000, "eps_s": e, "strain": 40.0, "frames": 20} for e in (0.1, 0.2, 0.3)],
    "bed": {"n_particles": 3000, "width": 60, "warmup": 0.6, "frames": 16},
}


def _row(scene, quantity, measured, predicted, *, se=float("nan"), sample="", tol=None, relative=True, note="",
         passed=None):
    diff = (measured - predicted) / predicted if relative else measured - predicted
    if passed is None and tol is not None:
        passed = bool(abs(diff) <= tol)
    return {"scene": scene, "quantity": quantity, "measured": float(measured), "predicted": float(predicted),
            "difference": float(diff), "relative": relative, "se": float(se), "sample": sample,
            "tolerance": tol, "passed": passed, "note": note}


def check_collision(workdir, *, engine="lammps", **params):
    """Two-particle and particle-wall collisions: measured restitution against the set value."""
    m = run_scene("collision", os.path.join(workdir, f"collision-{engine}"), engine=engine, overwrite=True, **params)
    e = m["particles"]["restitution"]
    steps = m["contact"]["t_c"] / m["contact"]["dt"]
    # data/calib: at ~20 steps per contact the step at which a contact ends scatters e by +-0.4 %; 1 %
    # covers it. The contact time is counted in whole steps: +-1 step.
    out = [
        _row("collision", "restitution, particle-particle", m["measured"]["restitution_pair"], e, tol=0.01,
             sample="1 collision", note=f"{engine}; t_c = {steps:.0f} steps"),
        _row("collision", "restitution, particle-wall", m["measured"]["restitution_wall"], e, tol=0.01,
             sample="1 impact", note=engine),
        _row("collision", "contact time, particle-particle [s]", m["measured"]["t_c_pair"], m["contact"]["t_c"],
             tol=1.0 / steps, sample="1 collision", note="counted in whole steps"),
    ]
    return out, m


def _global_theta(snap):
    v = snap.velocities - snap.velocities.mean(axis=0)
    return float((v**2).mean())


def check_hcs(workdir, *, engine="lammps", cells=(4, 4, 4), **params):
    """Haff's law (t_0 fit against Enskog) and I_s = I_s_e at the noise floor before clustering."""
    m = run_scene("hcs", os.path.join(workdir, f"hcs-{engine}"), engine=engine, overwrite=True, **params)
    snaps = list(iter_frames([m["dump"]], units="si"))
    t = np.array([s.timestep for s in snaps]) * m["contact"]["dt"]  # LIGGGHTS dumps carry no time
    theta = np.array([_global_theta(s) for s in snaps])
    n = m["n_particles"]
    d, e = m["particles"]["d_p"], m["particles"]["restitution"]
    theta0, t0, t0_se = fit_haff(t, theta, n)
    t0_enskog = haff_time_enskog(d, m["eps_s"], theta[0], e)
    resid = np.max(np.abs(theta / (theta0 / (1 + t / t0) ** 2) - 1))
    side, L_c = m["box"][0][1] - m["box"][0][0], m["vortex_critical_length"]
    rows = [
        # Enskog's molecular chaos and Maxwellian closure are accurate to a few per cent at eps_s = 0.15
        # (data/hcs: 5 %); with the fit's sampling error on top, 10 % is the tolerance.
        _row("hcs", "Haff time t_0 [s] (fit vs Enskog, CS g0)", t0, t0_enskog, se=t0_se, tol=0.10,
             sample=f"{n} particles, {len(t)} frames over {t[-1] / t0_enskog:.1f} t_0",
             note=f"{engine}; max |theta/Haff - 1| = {resid:.3f}"),
    ]
    # The premise of the noise-floor rows below: a homogeneous cooling state. Beyond L_c its shear modes
    # grow from t = 0 and the 4-cell central differences see exactly the longest ones; measured with 8000
    # particles at eps_s = 0.15, I_s_vel over t <= t_0 was +4 % (L/L_c = 0.70, e = 0.98), +26 % (1.10,
    # e = 0.95) and +42 % (1.53, e = 0.9) above the floor.
    rows.append(_row("hcs", "cube side / vortex critical length L_c (NS, Enskog viscosity)", side / L_c, 1.0,
                     passed=bool(side < L_c), sample=f"L = {side / d:.1f} d_p, L_c = {L_c / d:.1f} d_p",
                     note="below 1: the cooling state stays homogeneous (linear stability)"))
    # before clusters form: the early frames, t < t_0
    early = [s for s, ts in zip(snaps, t) if ts <= t0_enskog]
    ds, _ = analyze_frames(early, cells=cells, restitution=e, criteria="I_s")
    g0 = ds["g0"].values
    floor = noise_floor(ds, g0)
    n_cells = int(np.prod(cells)) * len(early)
    per_cell = n / np.prod(cells)
    # the same cells and per-cell count on the synthetic equilibrium scene
    syn = Uniform(cells, per_cell, eps_s=m["eps_s"], theta=float(theta[0]), d_p=d, restitution=e)
    sds, _ = analyze_frames([syn.sample(seed=k) for k in range(len(early))], cells=cells, restitution=e,
                            criteria="I_s")
    # Tolerance: 4 standard errors of the compared means plus 10 % for what the leading-order floor leaves
    # out (O(1/N) terms, the noise of D and of g0 through eps_s).
    for part in ("I_s_T", "I_s_vel"):
        vals = ds[part].values.ravel()
        se = vals.std(ddof=1) / np.sqrt(vals.size)
        pred = np.nanmean(floor[part])
        rows.append(_row("hcs", f"mean {part}, t <= t_0 (vs analytic noise floor)", vals.mean(), pred, se=se,
                         tol=4 * se / pred + 0.1, sample=f"{n_cells} cells, {per_cell:.0f} per cell",
                         note="floor of neqdiag.noise, leading order in 1/N"))
        syn_vals = sds[part].values.ravel()
        se2 = np.hypot(se, syn_vals.std(ddof=1) / np.sqrt(syn_vals.size))
        rows.append(_row("hcs", f"mean {part}, t <= t_0 (vs synthetic equilibrium)", vals.mean(), syn_vals.mean(),
                         se=se2, tol=4 * se2 / syn_vals.mean() + 0.1, sample=f"{n_cells} cells each",
                         note="Uniform scene, same cells, eps_s, theta0"))
    excess = (ds["I_s"] / ds["I_s_e"] - 1).values.ravel()
    pred = np.nanmean((floor["I_s_T"] + floor["I_s_vel"]) / ds["I_s_e"].values)
    se = excess.std(ddof=1) / np.sqrt(excess.size)
    rows.append(_row("hcs", "mean (I_s - I_s_e) / I_s_e, t <= t_0 (vs noise floor)", excess.mean(), pred,
                     se=se, tol=4 * se / pred + 0.1, sample=f"{n_cells} cells",
                     note="I_s = I_s_e up to the noise of I_s_T + I_s_vel"))
    return rows, {"meta": m, "times": t, "theta": theta, "theta0_fit": theta0, "t0_fit": t0, "ds": ds}


BUNDLED_HCS = os.path.join(os.path.dirname(__file__), "..", "..", "data", "hcs", "dump.hcs.liggghts.gz")


def check_bundled_hcs(path=BUNDLED_HCS, *, dt=2.5e-6, d_p=1e-3, restitution=0.9):
    """Haff fit of the bundled LIGGGHTS cooling run (data/hcs, 4000 particles) against Enskog."""
    snaps = list(iter_frames([path], units="si"))
    t = np.array([s.timestep for s in snaps]) * dt
    theta = np.array([_global_theta(s) for s in snaps])
    n = snaps[0].n_particles
    L = np.diff(snaps[0].box, axis=1).ravel()
    eps = n * np.pi * d_p**3 / 6 / np.prod(L)
    _, t0, se = fit_haff(t, theta, n)
    return [_row("hcs", "Haff time t_0 [s], bundled data/hcs LIGGGHTS run (fit vs Enskog)", t0,
                 haff_time_enskog(d_p, eps, theta[0], restitution), se=se, tol=0.10,
                 sample=f"{n} particles, {len(t)} frames", note="LIGGGHTS-PUBLIC 3.8.0, dt = 2.5e-6 s")]


def check_shear(workdir, *, engine="lammps", runs=None, cells_y=7):
    """Steady simple shear: theta/(d gamma_dot)^2 (seed 001 eq. 14), I_s_vel/I_s_e, Kn_vel near u = 0."""
    rows, runs_out = [], []
    for params in runs or QUICK["shear"]:
        eps = params["eps_s"]
        m = run_scene("shear", os.path.join(workdir, f"shear-{eps:g}"), engine="lammps", overwrite=True, **params)
        d, e, gd = m["particles"]["d_p"], m["particles"]["restitution"], m["shear_rate"]
        snaps = list(iter_frames([m["dump"]], units="si"))
        L = m["box"][1][1]
        th = []
        for s in snaps:
            v = s.velocities.copy()
            v[:, 0] -= gd * (s.positions[:, 1] - 0.5 * L)  # peculiar velocity about the imposed profile
            th.append(float((v**2).mean()) / (d * gd) ** 2)
        th = np.array(th)
        pred_th = float(shear_temperature_ratio(m["eps_s"], e))
        sample = f"{m['n_particles']} particles, {len(snaps)} frames over strain {m['strain'] / 2:g}-{m['strain']:g}"
        # frames are 1 strain unit apart, longer than the relaxation time 1/((1-e^2) collision rate): independent
        se_th = th.std(ddof=1) / np.sqrt(th.size)
        # sampling error (4 SE) plus 5 % for the closure; the DEM does not meet eq. 14 (see the notes)
        rows.append(_row("shear", f"theta/(d gamma_dot)^2, eps_s = {m['eps_s']:.3f} (eq. 14)", th.mean(), pred_th,
                         se=se_th, tol=4 * se_th / pred_th + 0.05, sample=sample,
                         note=f"chi_0 of seed 001 eq. 1; hardness {m['hardness']:g}"))
        pred_na = float(shear_temperature_ratio(m["eps_s"], e, anisotropy=False))
        rows.append(_row("shear", f"theta/(d gamma_dot)^2, eps_s = {m['eps_s']:.3f} (eq. 14, J without its "
                         "anisotropy factor)", th.mean(), pred_na, se=se_th, tol=4 * se_th / pred_na + 0.05,
                         sample=sample, note="diagnostic, not the seed's prediction"))
        ds, summ = analyze_frames(snaps, cells=(1, cells_y, 1), restitution=e, criteria="I_s,Kn_vel")
        h = L / cells_y
        inner = slice(1, cells_y - 1)  # central differences only
        ratio = (ds["I_s_vel"] / ds["I_s_e"]).isel(y=inner).mean(("x", "y", "z")).values
        eps_meas = float(ds["eps_s"].mean())
        pred = float(shear_entropy_ratio(eps_meas, e, cell_height_over_d=h / d))
        se_r = ratio.std(ddof=1) / np.sqrt(ratio.size)
        rows.append(_row("shear", f"I_s_vel / I_s_e, eps_s = {eps_meas:.3f} (eq. 14 theta)", ratio.mean(), pred,
                         se=se_r, tol=4 * se_r / pred + 0.05,
                         sample=f"{cells_y - 2} interior cells x {len(snaps)} frames",
                         note=f"g0 eq. 3.7; includes sub-cell shear (h = {h / d:.2f} d_p)"))
        pred_dem = float(shear_entropy_ratio(eps_meas, e, cell_height_over_d=h / d, theta_ratio=th.mean()))
        # with the DEM's own theta the comparison tests binning, gradients and eqs. 4.2-4.3 alone:
        # sampling error of both sides, 4 SE, plus 3 % for the eps_s and g0 noise of 5 cells
        rows.append(_row("shear", f"I_s_vel / I_s_e, eps_s = {eps_meas:.3f} (DEM theta)", ratio.mean(), pred_dem,
                         se=se_r, tol=4 * np.hypot(se_r / pred_dem, se_th / th.mean()) + 0.03,
                         sample=f"{cells_y - 2} interior cells x {len(snaps)} frames",
                         note="same formula with the measured theta/(d gamma_dot)^2"))
        # Kn_vel = d / (6 sqrt2 g0 eps |y - y_mid|): flagged (> 0.1) where the mean velocity vanishes
        kn = ds["Kn_vel"].where(np.isfinite(ds["Kn_vel"]), 1e30).median(("frame", "x", "z")).values
        yc = ds["y"].values - 0.5 * L
        g0 = float(radial_distribution(eps_meas))
        with np.errstate(divide="ignore"):
            kn_pred = d / (6 * np.sqrt(2) * g0 * eps_meas * np.abs(yc))
        mid = int(np.argmin(np.abs(yc)))
        rows.append(_row("shear", f"Kn_vel flagged (> 0.1) in the mid-plane cell, eps_s = {eps_meas:.3f}",
                         float(kn[mid] > 0.1), 1.0, relative=False, tol=0.0,
                         sample=f"median over {len(snaps)} frames", note=f"median Kn_vel = {kn[mid]:.3g}"))
        far = int(np.argmax(np.abs(yc)))
        rows.append(_row("shear", f"Kn_vel at |y - y_mid| = {abs(yc[far]) / d:.1f} d_p, eps_s = {eps_meas:.3f}",
                         float(kn[far]), float(kn_pred[far]), tol=0.25, sample=f"median over {len(snaps)} frames",
                         note="edge cell, one-sided gradient"))
        runs_out.append({"meta": m, "theta_ratio": th, "ds": ds, "summary": summ})
    if len(runs_out) >= 2:
        a, b = runs_out[0], runs_out[-1]
        ea, eb = a["meta"]["eps_s"], b["meta"]["eps_s"]
        ta, tb = a["theta_ratio"], b["theta_ratio"]
        meas = ta.mean() / tb.mean()
        se = meas * np.hypot(ta.std(ddof=1) / ta.mean() / np.sqrt(ta.size), tb.std(ddof=1) / tb.mean() / np.sqrt(tb.size))
        pred = float(shear_temperature_ratio(ea, 0.9) / shear_temperature_ratio(eb, 0.9))
        rows.append(_row("shear", f"theta ratio eps_s {ea:.2f} / {eb:.2f} (eq. 14)", meas, pred, se=se,
                         tol=max(0.08, 4 * se / pred), sample="both runs", note="tests the eps_s dependence of eq. 14"))
    return rows, runs_out


def check_bed(workdir, *, engine="lammps", **params):
    """Vibrated bed: heterogeneous fields, p < 1 for Kn_gran and Kn_vel, free-surface cells counted."""
    m = run_scene("bed", os.path.join(workdir, f"bed-{engine}"), engine=engine, overwrite=True, **params)
    d = m["particles"]["d_p"]
    (x0, x1), (y0, y1), (_, z1) = m["box"]
    nx = max(1, int(round((x1 - x0) / (3 * d))))  # the seed's cells: 3 d_p, one cell over the depth
    nz = max(1, int(round(z1 / (3 * d))))
    bounds = (x0, x1, y0, y1, 0.0, nz * (x1 - x0) / nx)
    ds, summ = analyze([m["dump"]], cells=(nx, 1, nz), restitution=m["particles"]["restitution"], bounds=bounds)
    rows = []
    prof = ds["eps_s"].mean(("frame", "x", "y")).values
    # rows with 5 or more particles per cell on average: theta there is not dominated by sampling
    th = ds["theta"].where(ds["count"] >= 2).mean(("frame", "x", "y")).values
    th = np.where(ds["count"].mean(("frame", "x", "y")).values >= 5, th, np.nan)
    rows.append(_row("bed", "eps_s max row / eps_s top occupied row", prof.max() / prof[prof > 0][-1], 10.0,
                     relative=False, passed=bool(prof.max() / prof[prof > 0][-1] > 10.0),
                     sample=f"{nz} rows x {nx} cells x {summ['frames']} frames", note="heterogeneous: > 10 expected"))
    ok = np.isfinite(th)
    rows.append(_row("bed", "theta max row / theta min row", np.nanmax(th) / np.nanmin(th[ok]), 2.0, relative=False,
                     passed=bool(np.nanmax(th) / np.nanmin(th[ok]) > 2.0), sample=f"{ok.sum()} rows",
                     note="heterogeneous: > 2 expected"))
    for c in ("Kn_gran", "Kn_vel", "I_s", "Kn_frac"):
        pc = summ["criteria"][c]["p"]
        rows.append(_row("bed", f"p({c})", pc, 1.0, relative=False,
                         passed=bool(pc < 1.0) if c in ("Kn_gran", "Kn_vel") else None,
                         sample=f"{summ['criteria'][c]['counts']}", note="expected p < 1 (steep gradients, free surface)"))
    # independent count of the cells with solids, and of the one-particle (free-surface) cells, from the dump
    edges = [np.linspace(bounds[0], bounds[1], nx + 1), np.array([y0, y1]), np.linspace(0.0, bounds[5], nz + 1)]
    solids = single = 0
    for s in iter_frames([m["dump"]], units="si"):
        pos = s.positions.copy()
        pos[:, 1] = y0 + np.mod(pos[:, 1] - y0, y1 - y0)
        hist = np.histogramdd(pos, bins=edges)[0]
        solids += int((hist > 0).sum())
        single += int((hist == 1).sum())
    counts = summ["criteria"]["I_s"]["counts"]
    denom = counts["valid"] + counts["between"] + counts["capped"]
    rows.append(_row("bed", "cells with solids (p's denominator) vs direct count", denom, solids, relative=False,
                     tol=0, sample=f"{summ['frames']} frames", note="empty cells excluded, capped cells kept"))
    one = (ds["count"] == 1).values
    at_cap = int((one & ~np.isfinite(ds["I_s"].values)).sum())
    rows.append(_row("bed", "one-particle cells counted with solids at the cap (I_s) vs direct count", at_cap,
                     single, relative=False, tol=0, sample=f"{summ['frames']} frames",
                     note=f"{counts['capped']} capped, {counts['nonfinite']} non-finite (theta = 0)"))
    return rows, {"meta": m, "ds": ds, "summary": summ}


def run_validation(workdir, *, full=False, engine="lammps"):
    """Run every check; return (rows, run info)."""
    cfg = FULL if full else QUICK
    t0 = time.perf_counter()
    rows = []
    rows += check_collision(workdir, engine=engine, **cfg["collision"])[0]
    rows += check_hcs(workdir, engine=engine, **cfg["hcs"])[0]
    if os.path.exists(BUNDLED_HCS):  # a source checkout; an installed package has no data/
        rows += check_bundled_hcs()
    rows += check_shear(workdir, runs=cfg["shear"])[0]
    rows += check_bed(workdir, engine=engine, **cfg["bed"])[0]
    return rows, {"wall_s": time.perf_counter() - t0, "mode": "full" if full else "quick", "engine": engine}


def _fmt(x):
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{x:.4g}"


def write_report(rows, info, path, command):
    """Write the Markdown table of every comparison."""
    lines = [
        "# Validation of neqdiag on real DEM runs",
        "",
        f"Generated by `{command}` on {datetime.date.today().isoformat()} ({platform.machine()}, "
        f"{os.cpu_count()} cores, Python {sys.version.split()[0]}); mode {info['mode']}, "
        f"engine {info['engine']} (shear: LAMMPS), {info['wall_s']:.0f} s. Do not edit by hand.",
        "",
        "Difference is (measured - predicted) / predicted, or measured - predicted where the tolerance",
        "column says 'abs'. SE is the standard error of the measured value from its sample.",
        "",
        "| scene | quantity | measured | predicted | difference | SE | sample | tolerance | pass | note |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        tol = "-" if r["tolerance"] is None else (f"{r['tolerance']:.3g}" + ("" if r["relative"] else " abs"))
        ok = "-" if r["passed"] is None else ("yes" if r["passed"] else "**no**")
        lines.append(f"| {r['scene']} | {r['quantity']} | {_fmt(r['measured'])} | {_fmt(r['predicted'])} | "
                     f"{_fmt(r['difference'])} | {_fmt(r['se'])} | {r['sample']} | {tol} | {ok} | {r['note']} |")
    failed = [r for r in rows if r["passed"] is False]
    lines += ["", "## Predictions the DEM did not meet", ""]
    if not failed:
        lines.append("None: every comparison is within its tolerance.")
    for r in failed:
        why = next((text for key, text in _WHY.items() if key in r["quantity"]), "not explained yet")
        lines.append(f"- {r['scene']}, {r['quantity']}: measured {_fmt(r['measured'])}, predicted "
                     f"{_fmt(r['predicted'])} ({100 * r['difference']:+.1f} %). {why}")
    lines += ["", _NOTES]
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write("\n".join(lines) + "\n")


_WHY = {
    "(eq. 14)": "The DEM temperature is 18-24 % below seed 001 eq. 14 at every solid fraction, at any sample "
                "size and at a hardness 10 times larger (checked: 1.89 against 1.96 at eps_s = 0.2), so it is "
                "neither noise nor softness. Dropping the anisotropy factor [1 + pi/12 (5 - 3(2 - e))/(3 - e)] "
                "of J in eq. 4 brings eq. 14 within 5-8 % (the 'J without' rows), and the eps_s dependence of "
                "eq. 14 is met (the 'theta ratio' row): the level of the shear-stress closure is what differs.",
    "(eq. 14 theta)": "Follows from the eq. 14 temperature above: with the DEM's own theta the same formula "
                      "agrees (the '(DEM theta)' rows), so the criteria and the binning are not at fault.",
    "I_s_vel, t <= t_0": "The velocity gradients of a cooling state grow above the equilibrium noise as the "
                         "cube approaches the vortex critical length L_c (see the 'cube side / vortex critical "
                         "length' row): with 8000 particles at eps_s = 0.15 the excess over t <= t_0 was +4 % at "
                         "L/L_c = 0.70 (e = 0.98), +26 % at 1.10 (e = 0.95) and +42 % at 1.53 (e = 0.9), while "
                         "every run matched the floor at t = 0. The 4-cell central differences see the longest "
                         "shear modes, the first to grow. I_s = I_s_e still holds to a few per cent.",
}

_NOTES = """## What the scenes are and what they test

- **collision** - two spheres head on and one on a wall; the Hooke damping is set from e by
  `neqdiag.scenes.contact.hooke_damping` and the measured e checks it.
- **hcs** - homogeneous cooling in a periodic cube, no gravity, no walls. Haff's law
  theta = theta_0 / (1 + t/t_0)^2 is fitted to the global theta of every dump frame (weights from the
  chi-square spread of theta with 3N degrees of freedom); the Enskog t_0 uses the measured theta_0 and the
  Carnahan-Starling g0. Before clustering (t <= t_0) I_s_T and I_s_vel are compared with the analytic noise
  floor of `neqdiag.noise` and with the same criteria measured on the synthetic equilibrium scene
  (`neqdiag.synthetic.Uniform`, same cells, particles per cell, eps_s and theta_0). That comparison needs a
  homogeneous cooling state: the cube must be narrower than the vortex critical length of linearised NS
  theory (`neqdiag.scenes.vortex_critical_length`; seed 002 cites Mitrano et al. 2011 for NS predicting
  this onset), about 20 d_p at eps_s = 0.15 and e = 0.9. The scenes use e = 0.95 (quick, 2000
  particles) and e = 0.98 (full, 8000), which keep L / L_c at 0.69-0.70; at e = 0.9 the full cube was
  1.5 L_c and its I_s_vel 42 % above the floor.
- **shear** - simple shear with Lees-Edwards boundaries on LAMMPS (triclinic box, `fix deform xy erate
  remap v`); LIGGGHTS-PUBLIC 3.8.0 is not used for it because its granular insertion and walls are built
  for orthogonal boxes and the triclinic deform path is undocumented there. The runner rewrites the
  triclinic dump as an orthogonal one (x wrapped into the box, y marked non-periodic), which today's
  reader handles. The prediction is seed 001 eq. 14 (from eqs. 2-9, steady homogeneous, s gamma_dot =
  Gamma) with chi_0 of seed 001 eq. 1 and e_eff = e_n (smooth spheres); for I_s_vel / I_s_e, D cancels and
  g0 is the analysis closure (seed 002 eq. 3.7). Centre binning adds the unresolved mean flow of a cell,
  gamma_dot^2 h^2 / 36, to theta; the prediction includes it.
- **bed** - vertically vibrated pseudo-2D bed (gravity, a sinusoidal floor, walls at x, periodic y), cells
  of 3 d_p with one cell over the depth as in the seed. Cells with one particle (the free surface) have
  theta = 0 and infinite criteria: they count as cells with solids at the cap, empty cells are left out.
"""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m neqdiag.scenes.validate", description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="CI sizes (default)")
    mode.add_argument("--full", action="store_true", help="larger samples")
    ap.add_argument("--engine", default="lammps", choices=("lammps", "liggghts"))
    ap.add_argument("--workdir", default="validation-runs", help="where the scene runs are kept")
    ap.add_argument("-o", "--output", default=os.path.join("docs", "validation.md"))
    args = ap.parse_args(argv)
    rows, info = run_validation(args.workdir, full=args.full, engine=args.engine)
    cmd = "python -m neqdiag.scenes.validate " + ("--full" if args.full else "--quick") + (
        f" --engine {args.engine}" if args.engine != "lammps" else "")
    write_report(rows, info, args.output, cmd)
    failed = [r for r in rows if r["passed"] is False]
    print(f"{len(rows)} comparisons, {len(failed)} outside tolerance; wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
