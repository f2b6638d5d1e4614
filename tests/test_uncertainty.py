"""Bootstrap confidence intervals of p (neqdiag.uncertainty) and the summary keys."""

import os

import numpy as np

import neqdiag as nd
from neqdiag.grid import Grid
from neqdiag.pipeline import analyze_frames
from neqdiag.stats import CriterionStats
from neqdiag.synthetic import Hole
from neqdiag.uncertainty import bootstrap_frame, combine_replicates, resample_within_cells


def test_resampling_keeps_cell_counts_and_draws_from_the_cell():
    """Every resampled particle comes from its own cell; counts per cell are unchanged."""
    sc = Hole((6, 6, 1), 20)
    s = sc.sample(seed=1)
    r = resample_within_cells(s, sc.grid, np.random.default_rng(0))
    a = nd.bin_particles(s, sc.grid)["count"].values
    b = nd.bin_particles(r, sc.grid)["count"].values
    np.testing.assert_array_equal(a, b)
    # velocities are a subset of the originals (drawn, not invented)
    assert np.isin(r.velocities[:, 0], s.velocities[:, 0]).all()
    assert len(np.unique(r.velocities[:, 0])) < len(s.velocities)  # with replacement


def _p_and_ci(scene, crit, thr, seed, n_boot):
    s = scene.sample(seed=seed)
    ds = nd.bin_particles(s, scene.grid)
    m = nd.compute_criteria(ds, restitution=scene.restitution, criteria=[crit])
    st = CriterionStats(threshold=thr)
    st.add(m[crit].values, ds["count"].values > 0)
    p = st.summary()["p"]
    rng = np.random.default_rng(seed)
    rep = bootstrap_frame(s, scene.grid, [crit], n_boot=n_boot, rng=rng, restitution=scene.restitution,
                          threshold=thr, cap=10.0, edges={crit: st.edges}, bin_kw={}, crit_kw={})
    est = {crit: (p, np.asarray(st.summary()["pdf"]["density"]), np.diff(st.edges))}
    return p, combine_replicates([rep], est, rng=rng)[crit]["p_ci"]


def test_ci_coverage_on_repeated_synthetic_draws():
    """95 % intervals of p cover E[p] in at least 35 of 40 independent draws.

    Scene: hole (12 x 12 x 1 cells, 100 particles per cell), Kn_gran with the threshold at the
    80th percentile of its exact values, so that p is neither 0 nor 1 and the cells near the
    threshold are resolved above the noise floor (Kn_gran's noise rms there is ~1/4 of the
    threshold). Target: E[p], the mean p over 100 further independent draws (its standard error,
    sd/10, is a tenth of the interval's half-width). 40 bootstrap replicates per draw. If the
    coverage were exactly 0.95, the number of covering intervals would be Binomial(40, 0.95) and
    fewer than 35 would happen with probability 1.4 %; the draws are seeded, so the test is
    deterministic (measured: 36 of 40 with the centred interval, 39 with the percentile one it replaced,
    mean width 0.054 against sd(p) = 0.015).
    """
    assert _covering(per_cell=100, targets=range(2000, 2100), draws=range(1000, 1040)) >= 35


def _covering(*, per_cell, targets, draws):
    """How many of the ``draws`` (seeds) give 95 % intervals (40 replicates) of Kn_gran's p that hold E[p],
    the mean p over the ``targets`` draws: the hole scene (12 x 12 x 1 cells, ``per_cell`` particles a cell),
    the threshold at the 80th percentile of Kn_gran's exact values. Each interval holds its own p too."""
    sc = Hole((12, 12, 1), per_cell, depth=0.9, boost=3.0, width=0.12)
    crit = "Kn_gran"
    thr = float(np.quantile(sc.truth([crit])[crit].values, 0.8))
    target = []
    for seed in targets:
        ds = nd.bin_particles(sc.sample(seed=seed), sc.grid)
        v = nd.compute_criteria(ds, restitution=0.9, criteria=[crit])[crit].values
        target.append(np.count_nonzero(v <= thr) / v.size)
    e_p = float(np.mean(target))
    covered = 0
    for seed in draws:
        p, (lo, hi) = _p_and_ci(sc, crit, thr, seed, 40)
        assert lo <= p <= hi
        covered += lo <= e_p <= hi
    return covered


def test_ci_coverage_where_the_percentile_interval_missed():
    """The same scene at 25 particles per cell, where the replicates' percentile interval sat 2.4 sd(p) below
    p (resampling adds noise to criteria already noisy) and covered E[p] in 0.375 +- 0.024 of 400 draws (an
    independent reviewer's measurement): the interval centred on p covers it in at least 34 of 40 draws.
    Binomial(40, 0.95) gives fewer than 34 with probability 0.34 %, Binomial(40, 0.375) 34 or more with
    probability 8e-10; target E[p] from 150 further draws (standard error sd/12, an eighth of the
    interval's half-width); the draws are seeded, so the test is deterministic (measured: 37 of 40; the
    percentile interval, kind="percentile": 13 of 40)."""
    assert _covering(per_cell=25, targets=range(5000, 5150), draws=range(3000, 3040)) >= 34


def test_kn_frac_of_one_frame_has_no_interval():
    """One frame, one particle size: every replicate keeps each cell's count, so Kn_frac's replicates are all p
    and [p, p] was reported under the 95 % level. Now null, with a note; with two frames there is an interval."""
    sc = Hole((8, 8, 1), 30, depth=0.6)
    _, one = analyze_frames([sc.sample(seed=1)], cells=(8, 8, 1), restitution=0.9, criteria="Kn_frac,Kn_gran",
                            bootstrap=20, seed=1)
    assert one["criteria"]["Kn_frac"]["p_ci"] is None and "one frame" in one["criteria"]["Kn_frac"]["p_ci_note"]
    assert one["criteria"]["Kn_frac"]["pdf"]["density_ci"] is None
    assert one["criteria"]["Kn_gran"]["p_ci"] is not None and "p_ci_note" not in one["criteria"]["Kn_gran"]
    snaps = [sc.sample(seed=k) for k in range(2)]
    for k, s in enumerate(snaps):
        s.timestep = k
    _, two = analyze_frames(snaps, cells=(8, 8, 1), restitution=0.9, criteria="Kn_frac", bootstrap=20, seed=1)
    assert two["criteria"]["Kn_frac"]["p_ci"] is not None


def test_summary_carries_p_ci_and_method_over_frames():
    """analyze_frames: p_ci = [lo, hi] around p for every criterion, the method stated, frames resampled."""
    sc = Hole((8, 8, 1), 30, depth=0.6)
    snaps = [sc.sample(seed=k) for k in range(3)]
    _, summary = analyze_frames(snaps, cells=(8, 8, 1), restitution=0.9, criteria="I_s,Kn_gran",
                                bootstrap=20, seed=1)
    assert summary["confidence"]["replicates"] == 20
    assert "frames resampled" in summary["confidence"]["method"]
    for c in ("I_s", "Kn_gran", "I_s_T", "I_s_vel", "I_s_e"):
        lo, hi = summary["criteria"][c]["p_ci"]
        assert 0.0 <= lo <= hi <= 1.0
        assert summary["criteria"][c]["p_ci_method"].startswith("bootstrap, the replicates' central spread")
        assert lo <= summary["criteria"][c]["p"] <= hi  # placed about p
        dlo, dhi = summary["criteria"][c]["pdf"]["density_ci"]
        assert len(dlo) == len(summary["criteria"][c]["pdf"]["density"])
        assert np.all(np.asarray(dlo) <= np.asarray(dhi))
    _, none = analyze_frames(snaps, cells=(8, 8, 1), restitution=0.9, criteria="Kn_gran", bootstrap=0)
    assert "p_ci" not in none["criteria"]["Kn_gran"]


def test_parallel_bootstrap_equals_serial(tmp_path):
    """Replicates are seeded per frame by (seed, timestep): two workers give the serial intervals."""
    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.pipeline import analyze

    sc = Hole((8, 8, 1), 25)
    paths = []
    for k in range(3):
        s = sc.sample(seed=k)
        s.timestep = 1000 * k
        paths.append(str(tmp_path / f"dump.{k}.liggghts"))
        write_lammps_dump(paths[-1], s)
    kw = dict(cells=(8, 8, 1), restitution=0.9, criteria="I_s,Kn_gran", bootstrap=10, seed=3)
    _, serial = analyze(paths, **kw)
    _, par = analyze(paths, workers=2, **kw)
    for c in ("I_s", "Kn_gran"):
        assert serial["criteria"][c]["p_ci"] == par["criteria"][c]["p_ci"]
        assert serial["criteria"][c]["pdf"]["density_ci"] == par["criteria"][c]["pdf"]["density_ci"]


def test_the_replicates_do_not_depend_on_how_the_inputs_are_named(tmp_path, monkeypatch):
    """``../in/m0.dump``, its absolute path (as --scheduler wants it) and a copy of the folder elsewhere draw the
    same replicates (seeded by the name as given they differed, and a run resumed under the other spelling mixed
    the two: a probe); two files of one name in two folders of a batch still draw apart."""
    import shutil

    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.pipeline import analyze

    sc = Hole((6, 6, 1), 20)
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        for k in range(2):
            s = sc.sample(seed=k + (run == "b"))
            s.timestep = 1000 * k
            write_lammps_dump(tmp_path / run / f"dump.{k}.lammps", s)
    shutil.copytree(tmp_path / "a", tmp_path / "copy")
    kw = dict(cells=(6, 6, 1), restitution=0.9, criteria="I_s,Kn_gran", bootstrap=8, seed=3)
    monkeypatch.chdir(tmp_path / "b")
    got = [analyze([f"{d}/dump.{k}.lammps" for k in range(2)], **kw)[1]["criteria"]
           for d in ("../a", str(tmp_path / "a"), str(tmp_path / "copy"))]
    assert got[0] == got[1] == got[2]
    # a batch of both folders: files of one name (and timestep) in two folders keep two names, two seeds
    from neqdiag.pipeline import _bootstrap_seed, _source_base

    paths = [str(tmp_path / d / "dump.0.lammps") for d in ("a", "b")]
    base = _source_base(paths)
    assert base == os.path.realpath(tmp_path)
    snap = sc.sample(seed=0)
    seeds = []
    for p in paths:
        snap.source = f"{p}, frame 0"
        seeds.append(_bootstrap_seed(3, snap, base))
    assert seeds[0] != seeds[1]


def test_no_two_frames_of_a_run_share_their_draws():
    """Each frame's replicates are seeded by its timestep and source (file and frame number), so the same
    particles draw differently under another source or timestep: files without timesteps (VTK, tables:
    -1), one file name in two folders, the same timestep in two files (replicate runs, restarts); and the
    same frame draws the same again (serial, parallel and resumed runs agree)."""
    import copy

    from neqdiag.criteria import expand_criteria
    from neqdiag.pipeline import analyze_frame

    sc = Hole((8, 8, 1), 25)
    wanted = expand_criteria("I_s")

    def replicates(timestep, source):
        s = copy.deepcopy(sc.sample(seed=1))
        s.timestep, s.source = timestep, source
        ds = analyze_frame(s, sc.grid, restitution=0.9, criteria=wanted, bootstrap=8, seed=3)
        return ds.attrs["_bootstrap"]["I_s"][2]  # the replicates' histograms (valid, solids, hist)

    a = replicates(-1, "run/post/particles_100.vtp, frame 0")
    others = [(-1, "run/post/particles_200.vtp, frame 0"), (-1, "run/post/particles_100.vtp, frame 1"),
              (-1, "other/post/particles_100.vtp, frame 0"), (0, "run/post/particles_100.vtp, frame 0")]
    for step, source in others:
        assert not np.array_equal(a, replicates(step, source)), (step, source)
    np.testing.assert_array_equal(a, replicates(-1, "run/post/particles_100.vtp, frame 0"))
    b = replicates(4000, "rep1/dump.liggghts, frame 1")
    assert not np.array_equal(b, replicates(4000, "rep2/dump.liggghts, frame 1"))


def test_a_cell_is_never_resampled_into_one_particle():
    """Cells of 2 to 4 particles: no draw repeats one particle only (probability N^(1-N) each, kept it gave
    theta = 0 and +inf criteria that no real cell of N >= 2 has); with I_s_e, valid in every cell of two
    or more particles here (no gradient, D > 0), every replicate's p equals the estimate, where before the
    replicates' mean p sat ~0.1 below it (centre 0.83 for E[p] = 0.93 at 4 particles per cell)."""
    from neqdiag.snapshot import Snapshot

    rng = np.random.default_rng(5)
    g = Grid(((0, 0.03), (0, 0.003), (0, 0.03)), (10, 1, 10))
    n = rng.choice([1, 2, 3, 4], size=g.n_cells)  # particles per cell, one-particle cells among them
    ix, iz = np.divmod(np.repeat(np.arange(g.n_cells), n), 10)
    pos = np.column_stack([(ix + rng.random(n.sum())) * 3e-3, rng.random(n.sum()) * 3e-3,
                           (iz + rng.random(n.sum())) * 3e-3])
    s = Snapshot(positions=pos, velocities=rng.normal(0, 0.1, (n.sum(), 3)), diameters=np.full(n.sum(), 5e-4),
                 box=np.array([[0, 0.03], [0, 0.003], [0, 0.03]]), periodic=(False, False, False))
    for _ in range(50):
        r = resample_within_cells(s, g, rng)
        c = nd.bin_particles(r, g)
        assert (c["count"].values == nd.bin_particles(s, g)["count"].values).all()
        assert not ((c["count"].values >= 2) & (c["theta"].values == 0)).any()
    m = nd.compute_criteria(nd.bin_particles(s, g), restitution=0.9, criteria=["I_s_e"])
    st = CriterionStats()
    st.add(m["I_s_e"].values, nd.bin_particles(s, g)["count"].values > 0)
    assert st.counts["valid"] == np.count_nonzero(n >= 2)  # the premise: valid exactly where N >= 2
    rep = bootstrap_frame(s, g, ["I_s_e"], n_boot=20, rng=rng, restitution=0.9, threshold=0.1, cap=10.0,
                          edges={"I_s_e": st.edges}, bin_kw={}, crit_kw={})
    np.testing.assert_array_equal(rep["I_s_e"][0], st.counts["valid"])
