"""The whole analysis: dumps -> cell fields -> criteria -> statistics -> files."""

import glob
import json
import os
import warnings

import numpy as np
import xarray as xr

from . import __version__
from ._atomic import atomic_path
from .binning import bin_particles
from .criteria import compute_criteria, expand_criteria
from .errors import NeqdiagError
from .flags import FLAGS, count_flags
from .grid import Grid
from .io import iter_frames
from .noise import FLOOR_CRITERIA, FLOOR_QUANTILE, floor_fields, method_kappa
from .stats import CAP, THRESHOLD, CriterionStats
from .uncertainty import CI_METHOD, bootstrap_frame, combine_replicates

__all__ = ["analyze", "analyze_frames", "write_netcdf", "write_summary", "expand_inputs"]


def expand_inputs(inputs):
    """Expand globs; keep explicit names in the order given."""
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out = []
    for item in inputs:
        item = os.fspath(item)
        matches = sorted(glob.glob(item)) if any(ch in item for ch in "*?[") else [item]
        if not matches:
            raise NeqdiagError(f"{item}: no file matches")
        out.extend(matches)
    if not out:
        raise NeqdiagError("no input files given")
    return out


def _grid_for(snapshot, cells, bounds):
    if bounds is not None:
        b = np.asarray(bounds, dtype=float).reshape(3, 2)
        return Grid(tuple(map(tuple, b.tolist())), cells, snapshot.periodic)
    return Grid.from_box(snapshot.box, cells, snapshot.periodic)


def _check_box(snapshot, grid, frame):
    box = snapshot.box
    for a in range(3):
        if grid.periodic[a] and not np.allclose(box[a], grid.bounds[a], rtol=1e-6, atol=0):
            raise NeqdiagError(
                f"{snapshot.source}: the periodic box along {'xyz'[a]} is "
                f"[{box[a][0]:.6g}, {box[a][1]:.6g}] m but the grid (from frame 0) spans "
                f"[{grid.bounds[a][0]:.6g}, {grid.bounds[a][1]:.6g}] m; analyse such files separately"
            )


def analyze_frames(snapshots, *, cells, restitution, criteria=None, threshold=THRESHOLD, cap=CAP,
                   method="centre", width=None, weighting="number", unbiased=False, closure=None,
                   closure_kwargs=None, bounds=None, floor_quantile=FLOOR_QUANTILE, floor_positions="poisson",
                   bootstrap=100,
                   confidence=0.95, seed=0):
    """Analyse an iterable of snapshots on one grid.

    Parameters
    ----------
    snapshots : iterable of Snapshot
        Frames in SI units (from :func:`neqdiag.io.iter_frames` or synthetic).
    cells : tuple of 3 int
        Cells along x, y, z; the grid spans the first frame's box unless
        ``bounds`` (3 x (lo, hi) [m]) is given.
    restitution : float
        Normal restitution coefficient [-].
    criteria : str or list, optional
        Criteria to evaluate (default I_s, Kn_frac, Kn_gran, Kn_vel).
    threshold, cap : float
        Validity threshold (0.1) and PDF cap (10) of the seed [-].
    method, width, weighting, unbiased
        Particle-to-cell mapping and theta estimator, see
        :func:`neqdiag.bin_particles` (default: the seed's centre binning
        and number average).
    floor_quantile : float
        Noise level a gradient criterion must exceed not to be flagged
        ``below_noise_floor`` (see :mod:`neqdiag.noise`).
    floor_positions : {'poisson', 'hard_sphere'}
        Count statistics assumed for the solid-fraction noise (Kn_frac).
    bootstrap : int
        Bootstrap replicates for the confidence intervals of p and the PDFs
        (:mod:`neqdiag.uncertainty`); 0 skips them. Each replicate costs one
        more binning and evaluation of every frame.
    confidence : float
        Confidence level of the intervals.
    seed : int
        Seed of the bootstrap's random generator.

    Returns
    -------
    ds : xarray.Dataset
        Fields, criteria and flags with dims (frame, x, y, z).
    summary : dict
        The JSON summary (see :func:`write_summary`).
    """
    wanted = expand_criteria(criteria)
    stats = {c: CriterionStats(threshold=threshold, cap=cap) for c in wanted}
    frames, grid, times, steps = [], None, [], []
    bin_kw = {"method": method, "width": width, "weighting": weighting, "unbiased": unbiased}
    crit_kw = {"closure": closure, "closure_kwargs": closure_kwargs}
    below = {c: 0 for c in wanted if c in FLOOR_CRITERIA}
    rng, replicates = np.random.default_rng(seed), []
    for k, snap in enumerate(snapshots):
        if grid is None:
            grid = _grid_for(snap, cells, bounds)
        else:
            _check_box(snap, grid, k)
        fields = bin_particles(snap, grid, **bin_kw)
        crit = compute_criteria(fields, restitution=restitution, criteria=wanted, **crit_kw)
        solids = fields["count"].values > 0
        for c in wanted:
            stats[c].add(crit[c].values, solids)
        floors, low = floor_fields(fields, crit, wanted, restitution=float(restitution), quantile=floor_quantile,
                                   positions=floor_positions)
        for c, mask in low.items():
            below[c] += int(np.count_nonzero(mask))
        if low:
            crit["flags"].values[np.logical_or.reduce(list(low.values()))] |= FLAGS["below_noise_floor"][0]
        if bootstrap:
            replicates.append(bootstrap_frame(snap, grid, wanted, n_boot=int(bootstrap), rng=rng,
                                              restitution=restitution, threshold=threshold, cap=cap,
                                              edges={c: stats[c].edges for c in wanted},
                                              bin_kw=bin_kw, crit_kw=crit_kw))
        ds = xr.merge([fields, crit, xr.Dataset(floors, coords={a: fields[a] for a in ("x", "y", "z")})],
                      combine_attrs="override")
        frames.append(ds)
        times.append(snap.time)
        steps.append(snap.timestep)
    if not frames:
        raise NeqdiagError("no complete frame to analyse")
    out = xr.concat(frames, dim="frame", combine_attrs="override", data_vars="all")
    out = out.assign_coords(time=("frame", np.array(times, float)), timestep=("frame", np.array(steps, np.int64)))
    out["time"].attrs.update(units="s", long_name="simulation time")
    out["timestep"].attrs.update(long_name="integration step")
    out.attrs.update(
        title="neqdiag cell fields and continuum-validity criteria",
        neqdiag_version=__version__,
        restitution=float(restitution),
        threshold=float(threshold),
        cap=float(cap),
        binning_method=method,
        g0_closure=closure or "gidaspow_1994",
        cells=np.array(grid.shape, dtype=np.int32),
        noise_floor_quantile=float(floor_quantile),
        references="Zhao & Wang, J. Fluid Mech. (seed 002), eqs. 3.4-3.10, 4.1-4.3",
    )
    summary = {
        "frames": int(out.sizes["frame"]),
        "cells_per_frame": int(grid.n_cells),
        "grid": {"cells": list(grid.shape), "bounds_m": [list(b) for b in grid.bounds],
                 "periodic": list(grid.periodic), "cell_size_m": grid.spacing.tolist()},
        "method": method,
        "restitution": float(restitution),
        "threshold": float(threshold),
        "cap": float(cap),
        "g0_closure": closure or "gidaspow_1994",
        "criteria": {c: stats[c].summary() for c in wanted},
        "flags": count_flags(out["flags"].values),
        "neqdiag_version": __version__,
    }
    summary["mapping"] = {k: frames[0].attrs[k] for k in ("binning_method", "weighting", "theta_estimator",
                                                          "kernel_width_m", "kernel_cutoff_widths")
                          if k in frames[0].attrs}
    summary["noise_floor"] = _floor_summary(out, stats, below, floor_quantile, frames[0])
    summary["noise_floor"]["positions"] = floor_positions
    for c in wanted:
        if c in below:
            n = stats[c].n_solids
            summary["criteria"][c]["noise_floor"] = {"below_floor": below[c],
                                                     "below_floor_fraction": below[c] / n if n else None}
    if bootstrap:
        summary["confidence"] = {"level": float(confidence), "replicates": int(bootstrap), "method": CI_METHOD,
                                 "seed": int(seed)}
        est = {}
        for c in wanted:
            sc = summary["criteria"][c]
            est[c] = (sc["p"], np.asarray(sc["pdf"]["density"]), np.diff(stats[c].edges))
        for c, ci in combine_replicates(replicates, est, confidence=confidence, rng=rng).items():
            summary["criteria"][c]["p_ci"] = ci["p_ci"]
            summary["criteria"][c]["p_ci_method"] = CI_METHOD
            summary["criteria"][c]["pdf"]["density_ci"] = ci["pdf_density_ci"]
    return out, summary


def _floor_summary(out, stats, below, quantile, first):
    flagged = int(np.count_nonzero(out["flags"].values & FLAGS["below_noise_floor"][0]))
    solids = int(np.count_nonzero(out["count"].values > 0))
    kappa = method_kappa(first)
    return {
        "quantile": float(quantile),
        "method": "analytic, independent cells (leading order in 1/N)" if first.attrs["binning_method"] == "centre"
                  else "analytic variances x neighbour-correlation factors kappa measured by resampling "
                       "equilibrium samples through the same mapping",
        "kappa": kappa,
        "flagged_cells": flagged,
        "flagged_fraction": flagged / solids if solids else None,
        "criteria": [c for c in below],
    }


def analyze(inputs, *, cells, restitution, units="si", format=None, diameter=None, **kwargs):
    """Analyse dump files: read, bin, evaluate criteria, pool statistics.

    ``inputs`` is a path, a glob or a list of them; frames are streamed in
    order. Reader options: ``units`` (LAMMPS unit style of the files),
    ``format``, ``diameter`` (for dumps without radius/diameter columns, in
    the file's length unit). Other keywords go to :func:`analyze_frames`.
    """
    paths = expand_inputs(inputs)
    opts = {"units": units}
    if diameter is not None:
        opts["diameter"] = diameter
    ds, summary = analyze_frames(iter_frames(paths, format=format, **opts), cells=cells,
                                 restitution=restitution, **kwargs)
    ds.attrs["source"] = " ".join(os.path.basename(p) for p in paths)
    ds.attrs["input_units"] = units
    summary["inputs"] = paths
    summary["input_units"] = units
    return ds, summary


def write_netcdf(ds, path, *, overwrite=False):
    """Write the analysis Dataset to netCDF atomically (temporary name, then rename)."""
    enc = {v: {"zlib": True, "complevel": 1} for v in ds.data_vars}
    with atomic_path(path, overwrite=overwrite) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=enc)


def write_summary(summary, path, *, overwrite=False):
    """Write the JSON summary atomically; NaN is written as null."""
    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, float) and not np.isfinite(o):
            return None
        if isinstance(o, np.generic):
            return clean(o.item())
        return o

    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "w") as fh:
        json.dump(clean(summary), fh, indent=1, allow_nan=False)
        fh.write("\n")
