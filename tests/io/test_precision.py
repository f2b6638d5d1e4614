"""The precision floor reaches compute_criteria as the theta_unresolved flag, and info reports it."""

import os
import warnings
from decimal import Decimal

import numpy as np
import pytest

from neqdiag import Grid, Snapshot, bin_particles, compute_criteria
from neqdiag.cli import main
from neqdiag.flags import FLAGS
from neqdiag.io.checks import cell_theta_floor

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
BIT = FLAGS["theta_unresolved"][0]


def _snap(quantum):
    rng = np.random.default_rng(0)
    n = 400
    s = Snapshot(positions=rng.random((n, 3)), velocities=rng.normal(0, 1e-3, (n, 3)), diameters=1e-3,
                 box=[(0, 1)] * 3, periodic=(True, True, True))
    s.attrs["velocity_quantum"] = np.full((n, 3), quantum)
    return s


def test_flag_set_exactly_where_floor_exceeds_a_tenth_of_theta():
    assert BIT == 256 and FLAGS["low_order_gradient"][0] == 128  # appended, nothing renumbered
    grid = Grid.from_box([(0, 1)] * 3, (2, 2, 2), (True, True, True))
    # theta = 1e-6 m^2/s^2 within +-30 % (50 particles a cell: relative sd sqrt(2/(3*50)) = 0.12);
    # q = 5e-4 m/s gives floor = 3 q^2 / 36 = 2.1e-8, 5x under 0.1 theta (resolved everywhere);
    # q = 4e-3 m/s gives 1.3e-6, 13x over it (unresolved everywhere)
    for q, expect in ((5e-4, False), (4e-3, True)):
        s = _snap(q)
        fields = bin_particles(s, grid)
        floor = cell_theta_floor(s, grid)
        np.testing.assert_allclose(floor, 3 * q**2 / 36)
        flags = compute_criteria(fields, restitution=0.9, theta_floor=floor)["flags"].values
        want = floor > 0.1 * fields["theta"].values
        assert want.all() == expect and (~want).all() == (not expect)
        np.testing.assert_array_equal((flags & BIT) != 0, want)
    assert not np.any(compute_criteria(fields, restitution=0.9)["flags"].values & BIT)  # no floor, no flag


def test_info_without_velocities_or_sizes(capsys):
    assert main(["info", os.path.join(DATA, "h5md", "shear.mdanalysis.h5md")]) == 0
    out = capsys.readouterr().out
    assert "  units: position nm, velocity nm ps-1, time ps" in out
    assert "  particle diameters: not in the file (give --diameter or --type-diameter)" in out


def test_theta_floor_equals_the_plain_sum():
    """theta_floor adds q_x^2 + q_y^2 + q_z^2 left to right: equal, bit for bit, to the plain per-cell
    mean of sum(q^2, axis=1) / 36 (empty cells NaN)."""
    from neqdiag.io.precision import theta_floor

    rng = np.random.default_rng(5)
    q = 10.0 ** rng.uniform(-9, -1, (5000, 3))
    cell = rng.integers(0, 700, 5000)
    got = theta_floor(q, cell, 800)
    q2 = np.sum(q**2, axis=1) / 36.0
    for c in (0, 17, 699):
        sel = cell == c
        assert got[c] == np.bincount(np.zeros(sel.sum(), int), q2[sel])[0] / sel.sum()
    assert np.all(np.isnan(got[700:]))
    np.testing.assert_array_equal(got[:700], np.bincount(cell, q2, 700) / np.bincount(cell, minlength=700))


def _fixed_dump(path, vz_zero):
    """A settled bed printed '%.2f': most velocities print 0.00 or -0.00 (|v| < 0.005)."""
    rng = np.random.default_rng(5)
    n = 500
    pos = rng.uniform(0.001, 0.009, (n, 3))
    vel = rng.normal(0, 0.004, (n, 3))
    if vz_zero:
        vel[:, 2] = 0.0  # a column of exact zeros, which OVITO and %f both print '0.00'
    head = (f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 0.01\n0 0.01\n0 0.01\n"
            "ITEM: ATOMS id x y z vx vy vz radius\n")
    rows = "".join(f"{i + 1} {p[0]:.6g} {p[1]:.6g} {p[2]:.6g} {v[0]:.2f} {v[1]:.2f} {v[2]:.2f} 0.0002\n"
                   for i, (p, v) in enumerate(zip(pos, vel)))
    path.write_text(head + rows)
    return vel


@pytest.mark.parametrize("in_place", [True, False])
def test_printed_zeros_of_a_fixed_format_column_carry_its_quantum(tmp_path, monkeypatch, in_place):
    """'%.2f': a printed 0.00 is any |v| < 0.005, rounded like every other value, so every value of the
    column has q = 0.01 and the floor of a cell is exactly 3 q^2 / 36 (the zeros got q = 0: 0.7-0.8 of it
    on a LAMMPS bed, where a near-static bed's theta could pass as resolved). A column of zeros alone says
    nothing of its format and keeps q = 0. The same quanta without the C parser (the numpy reference)."""
    from neqdiag.io import iter_frames
    from neqdiag.io import lammps as lammps_mod

    if not in_place:  # the numpy path (as without the C extension): detect_digits and velocity_quantum
        monkeypatch.setattr(lammps_mod, "_parse_in_place", lambda *args, **kw: None)
    for vz_zero, components in ((False, 3), (True, 2)):
        path = tmp_path / f"f{vz_zero}.dump"
        vel = _fixed_dump(path, vz_zero)
        assert np.mean(np.abs(vel[:, 0]) < 0.005) > 0.5  # most print as zero
        (s,) = iter_frames(str(path))
        q = s.attrs["velocity_quantum"]
        want = np.full((len(vel), 3), 0.01)
        if vz_zero:
            want[:, 2] = 0.0
        np.testing.assert_array_equal(q, want)
        grid = Grid.from_box(s.box, (2, 2, 2), s.periodic)
        floor = cell_theta_floor(s, grid)
        filled = np.isfinite(floor) & (floor > 0)
        np.testing.assert_allclose(floor[filled], components * 0.01**2 / 36, rtol=1e-12)


def _printed_quanta(tokens):
    """One unit in the last printed digit of each token, in the format of its column judged, by hand,
    from all the column's tokens: where every token has the same number of decimals and none an
    exponent, '%.Nf' (q = 10^-N for every value); else '%.Ng' with N the most significant digits any
    token shows (%g drops trailing zeros, so the longest token tells), q = 10^(e - N + 1) for a token
    whose leading digit is the 10^e one, 0 for a printed zero (exact). Returns (quanta, format)."""
    digits = [Decimal(t) for t in tokens]
    decimals = {len(t.split(".")[1]) if "." in t else 0 for t in tokens}
    if not any("e" in t.lower() for t in tokens) and len(decimals) == 1 and decimals != {0}:
        (n,) = decimals
        return np.full(len(tokens), float(Decimal(1).scaleb(-n))), ("fixed", n)
    n = max(len(d.as_tuple().digits) for d in digits if d != 0)  # Decimal keeps no leading zero
    return np.array([float(Decimal(1).scaleb(d.adjusted() - n + 1)) if d != 0 else 0.0 for d in digits]), \
        ("relative", n)


def _wall_first_dump(path, wall, n_free=3000):
    """Moving-wall particles (0.5, 0.25, 0.125 m/s exactly, printed '0.5 0.25 0.125' by %g) listed first,
    in the cell x < 0.005, then free particles (sd 0.01 m/s: six printed digits) in the cell x > 0.005,
    all printed with %g as LAMMPS does. ``wall``: 'constant' (each component keeps its value: the first
    100 tokens of vx read as %.1f, of vy %.2f, of vz %.3f) or 'cycled' (each takes 0.5, 0.25 and 0.125 in
    turn: the first 100 read as %.3g). Returns the printed velocity tokens, (N, 3)."""
    rng = np.random.default_rng(11)
    n_wall = 120
    w = np.array([0.5, 0.25, 0.125])
    vel = np.r_[np.tile(w, (n_wall, 1)) if wall == "constant" else np.array([np.roll(w, k) for k in range(n_wall)]),
                rng.normal(0, 0.01, (n_free, 3))]
    pos = np.r_[rng.uniform(0.0001, 0.0049, (n_wall, 3)), rng.uniform(0.0001, 0.0049, (n_free, 3)) + [0.005, 0, 0]]
    toks = [["%g" % c for c in v] for v in vel]
    n = n_wall + n_free
    head = (f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff\n0 0.01\n0 0.005\n0 0.005\n"
            "ITEM: ATOMS id type x y z vx vy vz radius\n")
    rows = "".join(f"{i + 1} 1 {p[0]:g} {p[1]:g} {p[2]:g} {t[0]} {t[1]} {t[2]} 0.0001\n"
                   for i, (p, t) in enumerate(zip(pos, toks)))
    path.write_text(head + rows)
    return np.array(toks), n_wall


@pytest.mark.parametrize("wall", ["constant", "cycled"])
def test_velocity_format_read_from_every_value_not_the_first_100(tmp_path, monkeypatch, same_snapshots, wall):
    """Wall particles at exact short speeds first (LIGGGHTS/LAMMPS runs with prescribed-velocity walls or
    conveyors at low ids): a column's format is judged from all its tokens (%g: six digits), so the
    free particles' quanta are one unit in their own 6th digit (~1e-8 m/s), not in the 1st-3rd digit
    the first 100 tokens alone suggest (0.1 / 0.01 / 0.001 m/s: a floor of 2.8e-4 m^2/s^2 against
    theta ~1e-4, falsely flagged theta_unresolved). Exact equality: the parsers take the decade of a
    printed value's leading digit as Decimal does, and correctly rounded powers of ten, as float() of
    Decimal gives them. The same quanta from the C parser in one call, in pieces, in two threads'
    ranges (in pieces) and from the Python reference (detect_digits, velocity_quantum)."""
    from neqdiag import threads as th
    from neqdiag.io import iter_frames, lammps_block
    from neqdiag.io import lammps as lammps_mod

    path = tmp_path / "wall.dump"
    toks, n_wall = _wall_first_dump(path, wall)
    want = [_printed_quanta(list(toks[:, j])) for j in range(3)]
    assert [f for _, f in want] == [("relative", 6)] * 3
    want = np.column_stack([q for q, _ in want])

    def read():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return list(iter_frames(str(path)))

    one = read()
    (s,) = one
    np.testing.assert_array_equal(s.attrs["velocity_quantum"], want)
    assert s.attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}
    assert s.attrs["velocity_quantum"][:n_wall].max() == 1e-6  # 0.5 printed by %g: q = 1e-6 too

    grid = Grid.from_box(s.box, (2, 1, 1), s.periodic)
    floor = cell_theta_floor(s, grid)
    free = want[n_wall:]
    np.testing.assert_allclose(floor[1], np.sum(free**2) / 36 / len(free), rtol=1e-12)
    assert floor[1] < 1e-15  # against 2.8e-4 from the first 100 tokens' %.1f %.2f %.3f

    with monkeypatch.context() as m:  # pieces of 4 kB (~60 rows: the first two hold wall particles only)
        m.setattr(lammps_block, "_PIECE", 4096)
        same_snapshots(read(), one)
    with monkeypatch.context() as m:  # two threads' ranges, each in pieces (the first starts with the walls)
        combined = []
        real = lammps_block.Block._combine
        m.setattr(lammps_block.Block, "_combine", lambda self, *a: combined.append(real(self, *a)) or combined[-1])
        m.setattr(lammps_block, "_SPLIT_ROWS", 500)
        m.setattr(lammps_block, "_PIECE", 4096)
        th.set_threads(2)
        try:
            same_snapshots(read(), one)
        finally:
            th.set_threads(None)
        assert len(combined) == 1 and combined[0] is not None  # the ranges stood
    with monkeypatch.context() as m:  # the Python reference, as without the C extension
        m.setattr(lammps_mod, "_parse_in_place", lambda *args, **kw: None)
        (ref,) = read()
        np.testing.assert_array_equal(ref.attrs["velocity_quantum"], want)
        assert ref.attrs["printed_precision"] == s.attrs["printed_precision"]


@pytest.mark.parametrize("fmt", ["xyz", "table", "mercury"])
@pytest.mark.parametrize("wall", ["constant", "cycled"])
def test_other_readers_sample_the_format_over_the_whole_frame(tmp_path, fmt, wall):
    """The readers that sample a column's printed format (XYZ, tables, MercuryDPM) took the first values
    only: wall particles at exact short speeds first gave the free particles quanta 10^5-10^12 too large.
    They now also take values spread over the whole frame: the free particles' quanta are one unit in
    their 6th printed digit (%g: six digits), exactly as computed from the strings (see the test above)."""
    from neqdiag.io import iter_frames

    src = tmp_path / "wall.dump"
    toks, n_wall = _wall_first_dump(src, wall)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (ref,) = list(iter_frames(str(src)))
    pos, r = ref.positions.tolist(), (ref.diameters / 2).tolist()  # floats: repr prints them exactly
    rows = [(p, t, rr) for p, t, rr in zip(pos, toks, r)]
    if fmt == "xyz":
        path = tmp_path / "wall.xyz"
        path.write_text(f"{len(rows)}\nLattice=\"0.01 0 0 0 0.005 0 0 0 0.005\" pbc=\"F F F\" "
                        "Properties=species:S:1:pos:R:3:vel:R:3:radius:R:1\n"
                        + "".join(f"A {p[0]!r} {p[1]!r} {p[2]!r} {t[0]} {t[1]} {t[2]} {rr!r}\n" for p, t, rr in rows))
        opts = {}
    elif fmt == "table":
        path = tmp_path / "wall.csv"
        path.write_text("x,y,z,vx,vy,vz,radius\n"
                        + "".join(f"{p[0]!r},{p[1]!r},{p[2]!r},{t[0]},{t[1]},{t[2]},{rr!r}\n" for p, t, rr in rows))
        opts = {"box": ref.box}
    else:
        path = tmp_path / "wall.data"
        path.write_text(f"{len(rows)} 0 0 0 0 0.01 0.005 0.005\n"
                        + "".join(f"{p[0]!r} {p[1]!r} {p[2]!r} {t[0]} {t[1]} {t[2]} {rr!r} 0 0 0 0 0 0 0\n"
                                  for p, t, rr in rows))
        opts = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (s,) = list(iter_frames(str(path), **opts))
    want = np.column_stack([_printed_quanta(list(toks[:, j]))[0] for j in range(3)])
    np.testing.assert_array_equal(s.attrs["velocity_quantum"][n_wall:], want[n_wall:])
