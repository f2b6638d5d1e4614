"""Figures of seed 002 on any analysed run (matplotlib, no plt.show()).

Each function takes the analysis Dataset (or the JSON summary) and an
optional ``ax``, labels axes from ``long_name`` and ``units``, and returns
the axes.
"""

import numpy as np

__all__ = ["plot_map", "plot_pdfs", "plot_criterion_vs_eps", "save_figures"]

_STYLE = {"I_s": "C0", "Kn_frac": "C1", "Kn_gran": "C2", "Kn_vel": "C3",
          "I_s_T": "C4", "I_s_vel": "C5", "I_s_e": "C7"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _plane(da):
    """A 2-D view (horizontal, vertical) of a (x, y, z) field: drop single-cell
    axes, else average over the shortest axis."""
    sizes = {d: da.sizes[d] for d in ("x", "y", "z")}
    flat = [d for d, n in sizes.items() if n == 1]
    if flat:
        da = da.isel({flat[0]: 0})
    else:
        d = min(sizes, key=sizes.get)
        da = da.mean(d, skipna=True)
    return da


def plot_map(ds, name, *, frame=-1, ax=None, log=None, cap=10.0):
    """Map of one cell variable in one frame (seed Fig. 1a, b).

    Log colour scale when the positive values span more than a decade
    (or when ``log=True``); criteria are capped at ``cap`` as in the seed.
    """
    from matplotlib.colors import LogNorm

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 5))
    da = ds[name].isel(frame=frame) if "frame" in ds[name].dims else ds[name]
    if name.startswith(("I_s", "Kn")):
        da = da.where(~np.isinf(da), cap).clip(max=cap)
    da = _plane(da)
    vals = da.values[np.isfinite(da.values) & (da.values > 0)]
    if log is None:
        log = vals.size > 0 and vals.max() / vals.min() > 10
    norm = LogNorm(vmin=vals.min(), vmax=vals.max()) if log and vals.size else None
    dims = da.dims
    xs, ys = ds[dims[0]].values, ds[dims[1]].values
    m = ax.pcolormesh(xs, ys, da.values.T, norm=norm, shading="nearest", cmap="viridis")
    cb = ax.figure.colorbar(m, ax=ax)
    cb.set_label(f"{name} [{ds[name].attrs.get('units', '1')}]")
    ax.set_xlabel(f"{dims[0]} [m]")
    ax.set_ylabel(f"{dims[1]} [m]")
    ax.set_aspect("equal")
    ax.set_title(ds[name].attrs.get("long_name", name), fontsize=8)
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
    ax.set_yscale("log")
    ax.set_xlabel("criterion value [-]")
    ax.set_ylabel("PDF [-]")
    ax.legend(fontsize=7)
    ax.set_title(f"{summary['frames']} frame(s), {summary['cells_per_frame']} cells each", fontsize=8)
    return ax


def plot_criterion_vs_eps(ds, name="I_s", *, ax=None, cap=10.0):
    """A criterion against the solid fraction, coloured by density (seed Fig. 1c)."""
    from matplotlib.colors import LogNorm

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


def save_figures(ds, summary, directory):
    """Write the standard figures of a run as PNG files; return their paths."""
    import os

    plt = _plt()
    os.makedirs(directory, exist_ok=True)
    paths = []

    def save(fig, name):
        path = os.path.join(directory, name)
        fig.tight_layout()
        fig.savefig(path, dpi=150)
        plt.close(fig)
        paths.append(path)

    fig, ax = plt.subplots(figsize=(5, 3.6))
    plot_pdfs(summary, ax=ax)
    save(fig, "pdfs.png")
    names = [n for n in ("eps_s", "I_s") if n in ds]
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 5), squeeze=False)
    for ax, n in zip(axes[0], names):
        plot_map(ds, n, ax=ax, cap=summary.get("cap", 10.0))
    save(fig, "maps.png")
    if "I_s" in ds:
        fig, ax = plt.subplots(figsize=(4.5, 3.6))
        plot_criterion_vs_eps(ds, "I_s", ax=ax)
        save(fig, "I_s_vs_eps_s.png")
    if "cell_class" in ds and "structures" in summary:
        from .plots_structures import save_structure_figures  # structure figures (issue 8)

        save_structure_figures(ds, summary, directory, save)
    return paths
