"""Figures of the structure analysis (``--structures bubbles``): class map, per-class PDFs,
bubble statistics against height (seed 003 Fig. 6), I_s shares per class (seed 002 Fig. 2d).

Same conventions as :mod:`neqdiag.plots`: each function takes the Dataset or
the JSON summary and an optional ``ax``, and returns the axes.
"""

import numpy as np

from .structures import CLASSES

__all__ = ["plot_class_map", "plot_class_pdfs", "plot_bubble_stats", "plot_shares_by_class",
           "save_structure_figures"]

CLASS_COLOURS = {"empty": "#ffffff", "emulsion": "#8c6d31", "bubble_edge": "#e6550d",
                 "bubble_interior": "#3182bd", "freeboard": "#c7e9c0"}
PART_COLOURS = {"I_s_T": "tab:red", "I_s_vel": "tab:blue", "I_s_e": "tab:grey"}  # as in seed Fig. 2d


def _plt():
    """pyplot; Agg only when pyplot is not loaded yet, so that a notebook's inline backend stays."""
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _class_plane(da):
    """2-D (horizontal, height) view: drop one-cell axes, else the middle slice of the shortest."""
    sizes = {d: da.sizes[d] for d in ("x", "y", "z")}
    flat = [d for d, n in sizes.items() if n == 1]
    if flat:
        return da.isel({flat[0]: 0})
    d = min(sizes, key=sizes.get)
    return da.isel({d: sizes[d] // 2})


def plot_class_map(ds, *, frame=-1, ax=None, surface=True):
    """Map of the cell classes in one frame, with the bed surface and bubble numbers."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 5))
    da = _class_plane(ds["cell_class"].isel(frame=frame))
    names = list(CLASSES)
    values = [CLASSES[n][0] for n in names]
    cmap = ListedColormap([CLASS_COLOURS[n] for n in names])
    norm = BoundaryNorm(np.arange(min(values) - 0.5, max(values) + 1.5), cmap.N)
    d0, d1 = da.dims
    xs, ys = ds[d0].values, ds[d1].values
    ax.pcolormesh(xs, ys, da.values.T, cmap=cmap, norm=norm, shading="nearest",
                  edgecolors="#dddddd", linewidth=0.1)
    height = ds.attrs.get("height_axis", "z")
    if surface and "bed_surface" in ds and height == d1:
        surf = ds["bed_surface"].isel(frame=frame)
        surf = surf.isel({d: surf.sizes[d] // 2 for d in surf.dims if d != d0})  # the slice shown
        ax.step(xs, surf.values, where="mid", color="k", lw=0.8, label="bed surface")
    k = ds["frame"].size + frame if frame < 0 else frame
    if "bubble_frame" in ds and height == d1:
        sel = np.flatnonzero(ds["bubble_frame"].values == k)
        lab = _class_plane(ds["bubble_label"].isel(frame=frame)).values
        for j, i in enumerate(sel, start=1):
            where = np.argwhere(lab == j)
            if where.size:
                cx = xs[where[:, 0]].mean()
                ax.annotate(str(j), (cx, ds["bubble_height"].values[i]), ha="center", va="center",
                            fontsize=6)
    ax.legend(handles=[Patch(facecolor=CLASS_COLOURS[n], edgecolor="k", lw=0.3, label=n) for n in names],
              fontsize=6, loc="upper right", framealpha=0.9)
    ax.set_xlabel(f"{d0} [m]")
    ax.set_ylabel(f"{d1} [m]")
    ax.set_aspect("equal")
    thr = ds["cell_class"].attrs.get("bubble_threshold", 0.8)
    ax.set_title(f"cell classes, frame {k} (bubble: gas fraction > {thr:g})", fontsize=8)
    return ax


def plot_class_pdfs(summary, name="I_s", *, ax=None, classes=None):
    """PDF of one criterion per cell class, p per class in the legend."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.6))
    by = summary["criteria"][name]["by_class"]
    drawn = 0
    for cls in classes or [c for c in CLASSES if c != "empty"]:
        c = by.get(cls)
        if c is None or c["p"] is None:
            continue
        drawn += 1
        edges = np.asarray(c["pdf"]["edges"])
        dens = np.asarray(c["pdf"]["density"])
        centres = np.sqrt(edges[1:] * edges[:-1])
        n = c["counts"]["valid"] + c["counts"]["between"] + c["counts"]["capped"]
        ax.step(centres, np.where(dens > 0, dens, np.nan), where="mid",
                color=CLASS_COLOURS[cls] if cls != "freeboard" else "tab:green",
                label=f"{cls} (p = {c['p']:.3f}, {n} cells)")
    ax.axvline(summary.get("threshold", 0.1), color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(f"{name} [-]")
    ax.set_ylabel("PDF within the class [-]")
    if drawn:
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    else:  # no class with solids: no legend of nothing (matplotlib warned), no log axis without a value
        ax.text(0.5, 0.5, "no class with solids", transform=ax.transAxes, ha="center", va="center", fontsize=8,
                color="0.3")
    ax.set_title(f"{name} by structure, {summary['frames']} frame(s)", fontsize=8)
    return ax


def plot_bubble_stats(summary, *, axes=None):
    """Mean equivalent diameter and bubble count against height, pooled over frames (seed 003 Fig. 6)."""
    plt = _plt()
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(7, 3.4), sharey=True)
    st = summary["structures"]["bubbles"]
    vh = st["vs_height"]
    ax_d, ax_n = axes
    if vh is not None:
        e = np.asarray(vh["edges_m"])
        mid = 0.5 * (e[1:] + e[:-1])
        d = np.array([np.nan if v is None else v for v in vh["mean_d_eq_m"]])
        ax_d.plot(d * 1e3, mid * 1e3, "o-", color="tab:blue")
        ax_n.barh(mid * 1e3, vh["count_per_frame"], height=np.diff(e) * 1e3 * 0.9, color="tab:orange")
    ax_d.set_xlabel("mean equivalent diameter D_e [mm]")
    ax_d.set_ylabel(f"height {summary['structures']['height_axis']} [mm]")
    ax_n.set_xlabel("bubbles per frame [-]")
    ax_d.set_title(f"{st['count']} bubbles in {summary['frames']} frame(s)", fontsize=8)
    return axes


def plot_shares_by_class(summary, cls, *, ax=None):
    """Shares of I_s_T, I_s_vel, I_s_e against I_s in one class (seed 002 Fig. 2d, one class)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.2))
    sh = summary["structures"]["I_s_shares"]
    edges = np.asarray(sh["edges"])
    c = sh[cls]
    have = np.asarray(c["cells"]) > 0
    if have.any():
        parts = [np.array([np.nan if v is None else v for v in c["share"][p]]) for p in PART_COLOURS]
        x = np.sqrt(edges[1:] * edges[:-1])[have]
        ax.stackplot(x, *[p[have] for p in parts], labels=list(PART_COLOURS),
                     colors=list(PART_COLOURS.values()), step="mid")
        ax.legend(fontsize=6, loc="lower left")
    ax.set_xscale("log")
    lo = edges[np.argmax(have)] if have.any() else edges[0]
    ax.set_xlim(lo / 3, edges[-1])
    ax.set_ylim(0, 1)
    ax.set_xlabel("I_s [-]")
    ax.set_ylabel("share of I_s [-]")
    ax.set_title(f"{cls}: {int(np.sum(c['cells']))} cells", fontsize=8)
    return ax


def save_structure_figures(ds, summary, directory, save):
    """Class map, per-class PDFs, bubble statistics and shares; ``save(fig, name)`` writes one."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 5.5))
    plot_class_map(ds, ax=ax)
    save(fig, "class_map.png")
    names = [n for n in ("I_s", "Kn_frac", "Kn_gran", "Kn_vel") if n in summary["criteria"]]
    if names:
        fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names), 3.6), squeeze=False)
        for ax, n in zip(axes[0], names):
            plot_class_pdfs(summary, n, ax=ax)
        save(fig, "pdfs_by_class.png")
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.4), sharey=True)
    plot_bubble_stats(summary, axes=axes)
    save(fig, "bubbles_vs_height.png")
    if "I_s_T" in summary["criteria"]:
        shown = [c for c in CLASSES if c != "empty"]
        fig, axes = plt.subplots(1, len(shown), figsize=(3.6 * len(shown), 3.2), squeeze=False)
        for ax, c in zip(axes[0], shown):
            plot_shares_by_class(summary, c, ax=ax)
        save(fig, "I_s_shares_by_class.png")
