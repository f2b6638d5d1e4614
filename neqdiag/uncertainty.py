"""Bootstrap confidence intervals for the validity fraction p and the PDFs.

Two-stage bootstrap:

1. within each frame, the particles of every cell (by centre) are resampled
   with replacement, keeping each cell's count (a draw of a cell of two or
   more that repeats one particle only is drawn again: its theta would be 0),
   and the frame is binned and evaluated again (``n_boot`` replicates per
   frame);
2. with several frames, replicate b draws the frames with replacement and
   pools the replicate-b results of the drawn frames (the j-th copy of a
   frame drawn more than once uses replicate b + j), so frame-to-frame
   variation enters the interval.

What it covers: resampling particles reproduces the sampling noise of the
velocities (theta, u) given the particle positions; it does not redraw
the cell counts, so the Poisson noise of eps_s (Kn_frac) is not in it.
The interval is the replicates' spread about their median placed about the
estimate, [p - (m - q_lo), p + (q_hi - m)] (m the replicates' median, q their
quantiles). It covers the expected value of the estimator, E[p]: the p that this
grid, mapping and particle count give on average over samples. That is not the
exact p of the continuous fields: noise pushes criteria up (see
:mod:`neqdiag.noise`) and the stencils have an O(h^2) error, so E[p] differs from
the exact p by the noise bias and the discretisation bias, which an interval from
one sample cannot see. The percentile interval itself (``kind='percentile'``,
the default before 2026-12-15) sits where the replicates' p lies, and resampling
adds a second dose of noise to criteria already noisy: it was centred 1-6
standard deviations of p below p where many cells are near the threshold, and
covered E[p] in 0-76 % of draws (an independent reviewer's 200-400 draws of
the synthetic shear and hole scenes; the centred interval 92-97 % on those
where it was 0-38 %, Kn_vel at p ~ 0.06 74-82 %: there the replicates' spread is
~0.6 of p's). The reflected "basic" interval, meant to remove the noise bias
too, covered E[p] in only 53-80 % of draws on the synthetic hole scene
(``kind='basic'``). tests/test_uncertainty.py measures the coverage on repeated
synthetic draws.
"""

import numpy as np

from .binning import bin_particles, cell_index
from .criteria import compute_criteria
from .snapshot import Snapshot
from .stats import CriterionStats

__all__ = ["resample_within_cells", "bootstrap_frame", "combine_replicates", "CI_METHOD"]

CI_METHOD = ("bootstrap, the replicates' central spread (at the confidence level) about their median, placed about p: "
             "particles resampled "
             "with replacement within each cell (counts kept), frames resampled with replacement when there are "
             "several")


def resample_within_cells(snapshot, grid, rng):
    """A copy of ``snapshot`` whose particles are drawn with replacement within each centre cell."""
    cell = cell_index(snapshot.positions, grid, source=snapshot.source)
    order = np.argsort(cell, kind="stable")
    counts = np.bincount(cell, minlength=grid.n_cells)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    c = cell[order]
    draw = np.floor(rng.random(c.size) * counts[c]).astype(np.int64)
    _redraw_one_particle_cells(draw, counts, start, rng)
    pick = order[start[c] + draw]
    return Snapshot(positions=snapshot.positions[pick], velocities=snapshot.velocities[pick],
                    diameters=snapshot.diameters[pick], box=snapshot.box, periodic=snapshot.periodic,
                    time=snapshot.time, timestep=snapshot.timestep,
                    masses=None if snapshot.masses is None else snapshot.masses[pick],
                    source=snapshot.source)


def _redraw_one_particle_cells(draw, counts, start, rng):
    """Draw again, in place, the cells of two or more particles whose draws all repeat one particle.

    Such a draw (probability N^(1-N) for N particles: 1/2 for two, 1/9 for three) has theta = 0 and
    every theta-based criterion +inf, which a cell of N >= 2 particles of a real sample never has:
    kept, these draws pull the replicates' p below the estimate wherever cells hold few particles
    (the interval's centre at 0.83 for E[p] = 0.93 at 4 particles per cell). ``draw`` holds each
    particle's index within its cell, cell by cell (cells ``start``, ``counts``).
    """
    full = np.flatnonzero(counts)  # segments that tile ``draw``: reduceat needs strictly rising starts
    if not full.size:
        return
    a = start[full]
    cells = full[(np.minimum.reduceat(draw, a) == np.maximum.reduceat(draw, a)) & (counts[full] >= 2)]
    while cells.size:
        n = counts[cells]
        seg = np.cumsum(n) - n  # each cell's segment in the new draws
        d = np.floor(rng.random(int(n.sum())) * np.repeat(n, n)).astype(np.int64)
        draw[np.repeat(start[cells] - seg, n) + np.arange(d.size)] = d
        cells = cells[np.minimum.reduceat(d, seg) == np.maximum.reduceat(d, seg)]


def bootstrap_frame(snapshot, grid, wanted, *, n_boot, rng, restitution, threshold, cap, edges,
                    bin_kw, crit_kw):
    """Per-replicate category counts and histograms of one frame.

    Returns dict criterion -> (valid (B,), solids (B,), hist (B, bins)).
    """
    out = {c: (np.zeros(n_boot), np.zeros(n_boot), np.zeros((n_boot, edges[c].size - 1))) for c in wanted}
    for b in range(n_boot):
        snap = resample_within_cells(snapshot, grid, rng)
        fields = bin_particles(snap, grid, **bin_kw)
        crit = compute_criteria(fields, restitution=restitution, criteria=wanted, **crit_kw)
        solids = fields["count"].values > 0
        for c in wanted:
            st = CriterionStats(threshold=threshold, cap=cap, edges=edges[c])
            st.add(crit[c].values, solids)
            out[c][0][b] = st.counts["valid"]
            out[c][1][b] = st.n_solids
            out[c][2][b] = st.hist
    return out


def combine_replicates(per_frame, estimates, *, confidence=0.95, rng, kind="centred"):
    """Confidence intervals from the per-frame replicates.

    Parameters
    ----------
    per_frame : list of dict
        :func:`bootstrap_frame` results, one per frame.
    estimates : dict
        criterion -> (p, density, widths) of the real data.
    kind : {"centred", "percentile", "basic"}
        "centred" (the default): the replicates' central spread about their median, placed about p; the
        replicates' own "percentile" interval; the reflected "basic" one (module notes: their coverage).

    Returns
    -------
    dict
        criterion -> {"p_ci": [lo, hi], "pdf_density_ci": [lo list, hi list]}.
    """
    n_frames = len(per_frame)
    n_boot = per_frame[0][next(iter(per_frame[0]))][0].size
    if n_frames > 1:
        draws = rng.integers(0, n_frames, size=(n_boot, n_frames))
    else:
        draws = np.zeros((n_boot, 1), dtype=np.int64)
    alpha = 0.5 * (1.0 - confidence)
    result = {}
    for c, (p, density, widths) in estimates.items():
        valid = np.zeros(n_boot)
        solids = np.zeros(n_boot)
        hist = np.zeros((n_boot, widths.size))
        for b in range(n_boot):
            seen = {}
            for f in draws[b]:
                j = seen.get(f, 0)
                seen[f] = j + 1
                v, s, h = per_frame[f][c]
                r = (b + j) % n_boot
                valid[b] += v[r]
                solids[b] += s[r]
                hist[b] += h[r]
        with np.errstate(invalid="ignore", divide="ignore"):
            p_b = valid / solids
            dens_b = hist / (solids[:, None] * widths[None, :])
        if p is None or not np.all(np.isfinite(p_b)):
            result[c] = {"p_ci": None, "pdf_density_ci": None}
            continue
        q_lo, q_hi = np.quantile(p_b, [alpha, 1.0 - alpha])
        d_lo, d_hi = np.quantile(dens_b, [alpha, 1.0 - alpha], axis=0)
        if kind == "centred":  # the replicates' spread about their median, placed about the estimate
            m, dm = np.median(p_b), np.median(dens_b, axis=0)
            result[c] = {"p_ci": [float(np.clip(p - (m - q_lo), 0.0, 1.0)), float(np.clip(p + (q_hi - m), 0.0, 1.0))],
                         "pdf_density_ci": [np.maximum(density - (dm - d_lo), 0.0).tolist(),
                                            np.maximum(density + (d_hi - dm), 0.0).tolist()]}
            continue
        if kind == "percentile":
            result[c] = {"p_ci": [float(q_lo), float(q_hi)], "pdf_density_ci": [d_lo.tolist(), d_hi.tolist()]}
            continue
        result[c] = {
            "p_ci": [float(np.clip(2 * p - q_hi, 0.0, 1.0)), float(np.clip(2 * p - q_lo, 0.0, 1.0))],
            "pdf_density_ci": [np.maximum(2 * density - d_hi, 0.0).tolist(),
                               np.maximum(2 * density - d_lo, 0.0).tolist()],
        }
    return result
