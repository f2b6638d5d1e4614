"""Figures of seed 002 on any analysed run (matplotlib, no plt.show()).

Each function takes the analysis Dataset (or the JSON summary) and an
optional ``ax``, labels axes from ``long_name`` and ``units``, and returns
the axes.
"""

import textwrap

import numpy as np

__all__ = ["plot_map", "plot_pdfs", "plot_criterion_vs_eps", "entropy_shares", "plot_share_maps",
           "plot_shares_vs_I_s", "save_figures"]

_STYLE = {"I_s": "C0", "Kn_frac": "C1", "Kn_gran": "C2", "Kn_vel": "C3",
          "I_s_T": "C4", "I_s_vel": "C5", "I_s_e": "C7"}


def _plt():
    import os
    import sys

    import matplotlib

    # files only (Agg), unless the caller already chose a backend (a notebook's inline one, pyplot in use)
    if not os.environ.get("MPLBACKEND") and "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plane(da):
    """A 2-D view (horizontal, vertical) of a (x, y, z) field: drop single-cell
    axes, else average over the shortest axis."""
    d = _averaged_axis(da)
    if d is None:
        flat = [a for a in ("x", "y", "z") if da.sizes[a] == 1]
        return da.isel({flat[0]: 0})
    return da.mean(d, skipna=True)


def _averaged_axis(da):
    """The axis :func:`_plane` averages over (the shortest, where no axis has one cell), else None."""
    sizes = {d: da.sizes[d] for d in ("x", "y", "z")}
    if any(n == 1 for n in sizes.values()):
        return None
    return min(sizes, key=sizes.get)


def _readable_ticks(ax):
    """At most 4 ticks an axis: a map's coordinates in metres ('-0.010') ran into each other."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.yaxis.set_major_locator(MaxNLocator(4))


def _no_values(ax, what):
    """Say on the axes that there is nothing to draw (every value NaN: a criterion without a stencil, a run
    whose cells hold no solids)."""
    ax.text(0.5, 0.5, what, transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.3")


def plot_map(ds, name, *, frame=-1, ax=None, log=None, cap=10.0):
    """Map of one cell variable in one frame (seed Fig. 1a, b).

    Log colour scale when the positive values span more than a decade
    (or when ``log=True``); criteria are capped at ``cap`` as in the seed.
    """
    from matplotlib.colors import LogNorm, Normalize

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 5))
    da = ds[name].isel(frame=frame) if "frame" in ds[name].dims else ds[name]
    if name.startswith(("I_s", "Kn")):
        da = da.where(~np.isinf(da), cap).clip(max=cap)
    mean_over = _averaged_axis(da)
    da = _plane(da)
    vals = da.values[np.isfinite(da.values) & (da.values > 0)]
    if log is None:
        log = vals.size > 0 and vals.max() / vals.min() > 10
    norm = LogNorm(vmin=vals.min(), vmax=vals.max()) if log and vals.size else None
    if not np.isfinite(da.values).any():  # nothing to colour: a 0-1 bar, not matplotlib's -0.1 to 0.1
        norm = Normalize(vmin=0.0, vmax=1.0)
        _no_values(ax, "no finite value")
    dims = da.dims
    xs, ys = ds[dims[0]].values, ds[dims[1]].values
    m = ax.pcolormesh(xs, ys, da.values.T, norm=norm, shading="nearest", cmap="viridis")
    cb = ax.figure.colorbar(m, ax=ax, shrink=0.8, pad=0.1)  # clear of the last x tick label
    cb.set_label(f"{name} [{ds[name].attrs.get('units', '1')}]")
    ax.set_xlabel(f"{dims[0]} [m]")
    ax.set_ylabel(f"{dims[1]} [m]")
    ax.set_aspect("equal")
    _readable_ticks(ax)
    title = ds[name].attrs.get("long_name", name)
    if "frame" in ds[name].dims:  # which one is shown (the last, by default)
        n = ds.sizes["frame"]
        title += f" (frame {range(n)[frame]} of 0-{n - 1})"
    if mean_over is not None:  # a 3-D grid: the map is a mean, not a slice
        title += f", mean over {mean_over}"
    ax.set_title(textwrap.fill(title, 40), fontsize=8)  # wrapped: a long name ran into the next panel's bar
    return ax


def plot_pdfs(summary, *, names=("I_s", "Kn_frac", "Kn_gran", "Kn_vel"), ax=None):
    """PDFs of the criteria with p in the legend (seed Fig. 3)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.6))
    for name in names:
        c = summary["criteria"].get(name)
        if c is None:
            continue
        edges = np.asarray(c["pdf"]["edges"])
        dens = np.asarray(c["pdf"]["density"])
        centres = np.sqrt(edges[1:] * edges[:-1])
        p = c["p"]
        label = f"{name} (p = {p:.3f})" if p is not None else f"{name} (no solids)"
        ax.step(centres, np.where(dens > 0, dens, np.nan), where="mid", color=_STYLE.get(name), label=label)
    ax.axvline(summary.get("threshold", 0.1), color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    if any(np.any(np.asarray(c["pdf"]["density"]) > 0) for n in names if (c := summary["criteria"].get(n))):
        ax.set_yscale("log")  # (a log axis without a positive value made matplotlib fail at layout)
    else:
        _no_values(ax, "no cell with solids")
    ax.set_xlabel("criterion value [-]")
    ax.set_ylabel("PDF [-]")
    ax.legend(fontsize=7)
    ax.set_title(f"{summary['frames']} frame(s), {summary['cells_per_frame']} cells each", fontsize=8)
    return ax


def plot_criterion_vs_eps(ds, name="I_s", *, ax=None, cap=10.0):
    """A criterion against the solid fraction, coloured by density (seed Fig. 1c)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.6))
    eps = ds["eps_s"].values.ravel()
    v = ds[name].values.ravel()
    ok = np.isfinite(v) & (v > 0) & (eps > 0)
    if ok.any():
        hb = ax.hexbin(eps[ok], np.minimum(v[ok], cap), yscale="log", gridsize=40, bins="log",
                       mincnt=1, cmap="viridis")
        ax.figure.colorbar(hb, ax=ax).set_label("cells per bin")
    ax.set_xlabel("eps_s [-]")
    ax.set_ylabel(f"{name} [-]")
    return ax


_PARTS = ("I_s_T", "I_s_vel", "I_s_e")


def entropy_shares(ds):
    """Shares I_s_T / I_s, I_s_vel / I_s, I_s_e / I_s of each cell [-] (seed Fig. 2).

    Defined where I_s is finite and positive; NaN elsewhere (empty,
    one-particle and flagged cells), so the three shares sum to 1 where
    defined.
    """
    total = ds["I_s"]
    ok = np.isfinite(total) & (total > 0)
    for part in _PARTS:
        ok = ok & np.isfinite(ds[part])
    return {part: (ds[part] / total).where(ok) for part in _PARTS}


def plot_share_maps(ds, *, frame=-1, axes=None):
    """Maps of the shares of I_s_T, I_s_vel and I_s_e in I_s (seed Fig. 2a-c).

    Linear colour scale from 0 to 1 (a share never spans decades); cells
    where I_s is undefined are left blank. Returns the three axes.
    """
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(1, 3, figsize=(10, 4.2), constrained_layout=True)
    shares = entropy_shares(ds)
    labels = {"I_s_T": "I_s^T / I_s", "I_s_vel": "I_s^vel / I_s", "I_s_e": "I_s^e / I_s"}
    for ax, part in zip(axes, _PARTS):
        da = shares[part]
        da = da.isel(frame=frame) if "frame" in da.dims else da
        mean_over = _averaged_axis(da)
        da = _plane(da)
        dims = da.dims
        # show the rows of cells that hold solids, not the empty freeboard
        rows = np.flatnonzero(np.isfinite(da.values).any(axis=0))
        if rows.size:
            da = da.isel({dims[1]: slice(max(rows[0] - 1, 0), rows[-1] + 2)})
        m = ax.pcolormesh(da[dims[0]].values, da[dims[1]].values, da.values.T, vmin=0.0, vmax=1.0,
                          shading="nearest", cmap="magma")
        ax.figure.colorbar(m, ax=ax, shrink=0.8, pad=0.1).set_label(f"{labels[part]} [-]")
        ax.set_xlabel(f"{dims[0]} [m]")
        ax.set_ylabel(f"{dims[1]} [m]")
        ax.set_aspect("equal")
        _readable_ticks(ax)
        if not np.isfinite(da.values).any():
            _no_values(ax, "I_s undefined in every cell")
        ax.set_title(f"share of {part}" + (f", mean over {mean_over}" if mean_over else ""), fontsize=9)
    return axes


def shares_by_I_s(ds, *, bins_per_decade=4, cap=10.0):
    """Mean share of each part of I_s in log-spaced bins of I_s (seed Fig. 2d).

    Pools every frame. Returns (bin edges [-], dict part -> mean share per
    bin, cells per bin); bins without cells give NaN.
    """
    shares = entropy_shares(ds)
    total = ds["I_s"].values.ravel()
    ok = np.isfinite(shares["I_s_e"].values.ravel())
    v = np.minimum(total[ok], cap)
    if v.size == 0:
        return np.array([]), {p: np.array([]) for p in _PARTS}, np.array([], int)
    lo = np.floor(np.log10(v.min()) * bins_per_decade) / bins_per_decade
    hi = np.ceil(np.log10(v.max()) * bins_per_decade) / bins_per_decade
    edges = 10.0 ** np.arange(lo, hi + 0.5 / bins_per_decade, 1.0 / bins_per_decade)
    if edges.size < 2:
        edges = np.array([v.min() / 1.5, v.max() * 1.5])
    idx = np.clip(np.digitize(v, edges) - 1, 0, edges.size - 2)
    counts = np.bincount(idx, minlength=edges.size - 1)
    means = {}
    for part in _PARTS:
        s = np.bincount(idx, weights=shares[part].values.ravel()[ok], minlength=edges.size - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            means[part] = np.where(counts > 0, s / counts, np.nan)
    return edges, means, counts


def plot_shares_vs_I_s(ds, *, ax=None, bins_per_decade=4, cap=10.0):
    """Proportions of I_s_T, I_s_vel, I_s_e as a function of I_s (seed Fig. 2d).

    Stacked mean shares per log bin of I_s, pooled over frames; the
    number of cells per bin is written above the bars.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 3.8))
    edges, means, counts = shares_by_I_s(ds, bins_per_decade=bins_per_decade, cap=cap)
    if counts.size:
        left, width = edges[:-1], np.diff(edges)
        bottom = np.zeros(counts.size)
        for part in _PARTS:
            h = np.nan_to_num(means[part])
            ax.bar(left, h, width=width, bottom=bottom, align="edge", color=_STYLE[part], label=part,
                   edgecolor="white", linewidth=0.4)
            bottom += h
        for x, w, n in zip(left, width, counts):
            if n:
                ax.text(x * np.sqrt(1 + w / x), 1.01, str(n), ha="center", va="bottom", fontsize=6, rotation=90)
    ax.set_xscale("log")
    ax.set_ylim(0, 1.15)
    ax.set_xlabel("I_s [-]")
    ax.set_ylabel("mean share of I_s [-]")
    ax.set_title("cells per bin above the bars", fontsize=7, loc="right")
    if counts.size:
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, frameon=False)
    else:  # no bars: a legend of nothing made matplotlib warn
        _no_values(ax, "no cell with a finite, positive I_s")
    return ax


def _last_frame_with_particles(ds):
    """Index of the last frame with a particle in some cell (the maps' frame; a hopper that has emptied,
    a bed before its first insertion, ends or starts with empty frames), else the last frame."""
    if "frame" not in ds.dims or "count" not in ds:
        return -1
    count = ds["count"]
    occupied = np.flatnonzero((count.fillna(0) > 0).any([d for d in count.dims if d != "frame"]).values)
    return int(occupied[-1]) if occupied.size else -1


# every file save_figures may write (those of the structure figures too): a run refuses to replace them
# without --overwrite, as it refuses for its netCDF and JSON outputs
FIGURE_NAMES = ("pdfs.png", "maps.png", "I_s_vs_eps_s.png", "shares_maps.png", "shares_vs_I_s.png",
                "class_map.png", "pdfs_by_class.png", "bubbles_vs_height.png", "I_s_shares_by_class.png")


def save_figures(ds, summary, directory):
    """Write the standard figures of a run as PNG files; return their paths (the maps show the last frame
    with particles).

    Each figure is written to a temporary file beside its name and renamed onto it: an interrupted or
    failed write (a full disk) leaves no half-written PNG, and a symbolic link of that name is replaced,
    not followed (one pointing at an input would have had the input overwritten).
    """
    import os

    from ._atomic import atomic_path

    plt = _plt()
    os.makedirs(directory, exist_ok=True)
    paths = []

    def save(fig, name):
        assert name in FIGURE_NAMES, name
        path = os.path.join(directory, name)
        fig.tight_layout()
        try:
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=150, format="png")
        finally:
            plt.close(fig)
        paths.append(path)

    fig, ax = plt.subplots(figsize=(5, 3.6))
    plot_pdfs(summary, ax=ax)
    save(fig, "pdfs.png")
    names = [n for n in ("eps_s", "I_s") if n in ds]
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 5), squeeze=False)
    shown = _last_frame_with_particles(ds)
    for ax, n in zip(axes[0], names):
        plot_map(ds, n, frame=shown, ax=ax, cap=summary.get("cap", 10.0))
    save(fig, "maps.png")
    if "I_s" in ds:
        fig, ax = plt.subplots(figsize=(4.5, 3.6))
        plot_criterion_vs_eps(ds, "I_s", ax=ax)
        save(fig, "I_s_vs_eps_s.png")
    if all(n in ds for n in ("I_s",) + _PARTS):
        plane = _plane(ds["I_s"].isel(frame=shown) if "frame" in ds["I_s"].dims else ds["I_s"])
        wide = np.ptp(ds[plane.dims[0]].values) > 1.5 * np.ptp(ds[plane.dims[1]].values)
        # wide domains (a pseudo-2D bed's occupied part) stack the three maps; tall ones sit side by side
        fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.5)) if wide else plt.subplots(1, 3, figsize=(10, 4.2))
        plot_share_maps(ds, frame=shown, axes=axes)
        save(fig, "shares_maps.png")
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        plot_shares_vs_I_s(ds, ax=ax, cap=summary.get("cap", 10.0))
        save(fig, "shares_vs_I_s.png")
    if "cell_class" in ds and "structures" in summary:
        from .plots_structures import save_structure_figures  # structure figures (issue 8)

        save_structure_figures(ds, summary, directory, save)
    return paths
