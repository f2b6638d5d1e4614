"""Figures of seed 002 (Figs. 1-3) on real and constructed analyses."""

import os

import numpy as np
import pytest
import xarray as xr

from neqdiag import plots
from neqdiag.pipeline import analyze


DATA = os.path.join(os.path.dirname(__file__), "..", "data")


@pytest.fixture(scope="module")
def bed():
    """The bundled LIGGGHTS bed, seed-like cells (3 d_p, one over the depth)."""
    path = os.path.join(DATA, "bed", "dump.bed.liggghts")
    return analyze(path, cells=(20, 1, 8), restitution=0.9, bounds=(0, 0.06, 0, 0.006, 0, 0.024))


def _parts_dataset():
    """Four cells with known parts: shares (0.5, 0.25, 0.25), (0, 0, 1), (0.8, 0.1, 0.1) and one empty cell."""
    T = np.array([0.5, 0.0, 0.8, np.nan])
    V = np.array([0.25, 0.0, 0.1, np.nan])
    E = np.array([0.25, 0.002, 0.1, np.nan])
    data = {k: (("x", "y", "z"), v.reshape(4, 1, 1)) for k, v in
            {"I_s_T": T, "I_s_vel": V, "I_s_e": E, "I_s": T + V + E}.items()}
    return xr.Dataset(data, coords={"x": np.arange(4.0), "y": [0.0], "z": [0.0]})


def test_entropy_shares_exact():
    """Shares are part / I_s and sum to 1 where I_s is defined; NaN in the empty cell."""
    sh = plots.entropy_shares(_parts_dataset())
    assert np.allclose(sh["I_s_T"].values.ravel()[:3], [0.5, 0.0, 0.8])
    assert np.allclose(sh["I_s_e"].values.ravel()[:3], [0.25, 1.0, 0.1])
    total = sum(sh[p] for p in sh).values.ravel()
    assert np.allclose(total[:3], 1.0) and np.isnan(total[3])


def test_shares_by_I_s_bins():
    """Each cell falls in the log bin of its I_s; the bin mean is its share (one cell per bin here)."""
    edges, means, counts = plots.shares_by_I_s(_parts_dataset(), bins_per_decade=1)
    assert np.allclose(edges, [1e-3, 1e-2, 1e-1, 1.0])
    assert counts.tolist() == [1, 0, 2]  # I_s = 0.002; none; the two cells with I_s = 1 (top edge included)
    assert means["I_s_e"][0] == pytest.approx(1.0)
    assert np.isnan(means["I_s_T"][1])
    assert means["I_s_T"][2] == pytest.approx((0.5 + 0.8) / 2)


def test_share_figures_on_the_bed(bed, tmp_path):
    """Fig. 2a-c maps and Fig. 2d bars draw on a real run with labelled axes and units."""
    ds, _ = bed
    axes = plots.plot_share_maps(ds)
    assert [a.get_xlabel() for a in axes] == ["x [m]"] * 3
    assert all(a.get_ylabel() == "z [m]" for a in axes)
    ax = plots.plot_shares_vs_I_s(ds)
    assert ax.get_xscale() == "log" and ax.get_xlabel() == "I_s [-]"
    heights = [p.get_height() for p in ax.patches]
    assert max(heights) <= 1.0 + 1e-12


def test_seed_dominance_order_on_the_bed(bed):
    """Seed 002, Fig. 2d: I_s_e dominates the smallest I_s, I_s_T dominates at I_s >= 0.1."""
    ds, _ = bed
    edges, means, counts = plots.shares_by_I_s(ds)
    low = np.flatnonzero(counts)[0]
    assert means["I_s_e"][low] > 0.5
    sh = plots.entropy_shares(ds)
    high = (ds["I_s"] >= 0.1) & np.isfinite(sh["I_s_T"])
    assert int(high.sum()) > 30  # enough cells for a pooled mean
    pooled = {p: float(sh[p].where(high).mean()) for p in sh}
    assert pooled["I_s_T"] > 0.5 and pooled["I_s_T"] == max(pooled.values())


def test_save_figures_writes_all(bed, tmp_path):
    """save_figures (used by --figures) writes Figs. 1a-b, 1c, 2a-c, 2d and 3 as PNG."""
    ds, summary = bed
    paths = plots.save_figures(ds, summary, str(tmp_path))
    names = {os.path.basename(p) for p in paths}
    assert names == {"pdfs.png", "maps.png", "I_s_vs_eps_s.png", "shares_maps.png", "shares_vs_I_s.png"}
    assert all(os.path.getsize(p) > 10_000 for p in paths)


def test_maps_show_the_last_frame_with_particles(bed, tmp_path, monkeypatch):
    """A run that ends with empty frames (a hopper that has emptied): the maps drew an empty last frame."""
    ds, summary = bed
    empty = ds.isel(frame=[-1]).copy(deep=True)
    for name in ds.data_vars:
        if "frame" in ds[name].dims and ds[name].dtype.kind == "f":
            empty[name].values[...] = 0.0 if name == "count" else np.nan
    ended = xr.concat([ds, empty, empty], dim="frame")
    n = ended.sizes["frame"]
    shown = []
    real = plots.plot_map
    monkeypatch.setattr(plots, "plot_map", lambda d, name, frame=-1, **kw: (shown.append(frame),
                                                                          real(d, name, frame=frame, **kw))[1])
    plots.save_figures(ended, summary, str(tmp_path))
    assert shown and set(shown) == {n - 3}  # the bed's own last frame
    assert plots._last_frame_with_particles(ds) == ds.sizes["frame"] - 1
    assert plots._last_frame_with_particles(empty) == -1  # nothing anywhere: the last frame, as before


def test_map_log_scale_when_decades(bed):
    """plot_map picks a log colour scale for I_s (spans decades) and labels the colour bar with units."""
    from matplotlib.colors import LogNorm

    ds, _ = bed
    ax = plots.plot_map(ds, "I_s")
    assert isinstance(ax.collections[0].norm, LogNorm)
    n = ds.sizes["frame"]
    assert ax.get_title().endswith(f"(frame {n - 1} of 0-{n - 1})")  # the last, by default: said
    assert plots.plot_map(ds, "I_s", frame=0).get_title().endswith(f"(frame 0 of 0-{n - 1})")


def _empty_run(tmp_path):
    """A run whose frames hold no particle (a dump of 0 atoms): every p null, every density 0."""
    text = "".join(f"ITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n0\nITEM: BOX BOUNDS pp pp ff\n0 0.01\n0 0.01\n0 0.02\n"
                   "ITEM: ATOMS id type x y z vx vy vz radius\n" for k in (0, 100))
    path = tmp_path / "empty.dump"
    path.write_text(text)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the empty frames and the missing times are said; not these tests' point
        return analyze(str(path), cells=(3, 3, 6), restitution=0.9)


def test_figures_of_a_run_without_particles(tmp_path):
    """--figures on a run whose cells all lack solids failed with matplotlib's "Data cannot be log-scaled"
    (a log PDF axis with no positive value): a traceback, exit 1, no summary. The figures are now drawn, saying
    that there is nothing to show, and matplotlib warns nothing."""
    import warnings

    ds, summary = _empty_run(tmp_path)
    assert all(c["p"] is None for c in summary["criteria"].values())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = plots.save_figures(ds, summary, str(tmp_path / "figs"))
    assert {os.path.basename(p) for p in paths} >= {"pdfs.png", "maps.png", "shares_vs_I_s.png"}
    ax = plots.plot_pdfs(summary)
    assert ax.get_yscale() == "linear" and any(t.get_text() == "no cell with solids" for t in ax.texts)


def test_structure_figures_of_a_run_without_particles(tmp_path):
    """The same with --structures bubbles: the per-class PDF figure called legend() of no lines (matplotlib
    warned) on a log axis without a value."""
    import warnings

    from neqdiag import plots_structures

    text = ("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n0\nITEM: BOX BOUNDS pp pp ff\n0 0.01\n0 0.01\n0 0.02\n"
            "ITEM: ATOMS id type x y z vx vy vz radius\n")
    (tmp_path / "e.dump").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, summary = analyze(str(tmp_path / "e.dump"), cells=(3, 3, 6), restitution=0.9, structures="bubbles")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = plots.save_figures(ds, summary, str(tmp_path / "figs"))
        ax = plots_structures.plot_class_pdfs(summary)
    assert "pdfs_by_class.png" in {os.path.basename(p) for p in paths}
    assert ax.get_legend() is None and ax.get_yscale() == "linear"


def test_shares_vs_I_s_without_a_defined_I_s_warns_nothing():
    """No cell with a finite, positive I_s (one occupied cell, no stencil): ax.legend() of no bars made
    matplotlib warn "No artists with labels found to put in legend"; the axes now say there is nothing."""
    import warnings

    ds = _parts_dataset()
    for name in ("I_s", "I_s_T", "I_s_vel", "I_s_e"):
        ds[name].values[...] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ax = plots.plot_shares_vs_I_s(ds)
        axm = plots.plot_map(ds, "I_s")
    assert ax.get_legend() is None and any("no cell" in t.get_text() for t in ax.texts)
    norm = axm.collections[0].norm  # no value: a 0-1 colour bar, not matplotlib's -0.1 to 0.1
    assert (norm.vmin, norm.vmax) == (0.0, 1.0) and any(t.get_text() == "no finite value" for t in axm.texts)


def test_a_map_of_a_3d_grid_says_it_is_a_mean():
    """On a grid without a one-cell axis the maps average over the shortest axis: the title said nothing of it
    and read as a slice."""
    rng = np.random.default_rng(2)
    v = rng.random((3, 4, 5))
    ds = xr.Dataset({"eps_s": (("x", "y", "z"), v, {"long_name": "solid volume fraction"})},
                    coords={"x": np.arange(3.0), "y": np.arange(4.0), "z": np.arange(5.0)})
    ax = plots.plot_map(ds, "eps_s")
    assert ax.get_title().endswith("mean over x")
    np.testing.assert_allclose(ax.collections[0].get_array().reshape(5, 4), v.mean(0).T)
