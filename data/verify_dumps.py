#!/usr/bin/env python3
"""Sanity checks for the LIGGGHTS dumps in data/bed and data/hcs (numpy only).

Usage:  python3 data/verify_dumps.py            (from the repo root or from data/)

Checks per dump: number of frames, N per frame, columns, that velocities are
non-trivial, that all particles stay inside the box (and above the moving floor
for the bed), minimum pair distance (overlaps), and reports the solid fraction
and the granular temperature theta = <|v - <v>|^2>/3 per frame.  For the HCS it
fits Haff's law theta(t) = theta0 / (1 + t/tau)^2 and compares tau with the
Enskog estimate.
"""
import gzip
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
EXPECTED_COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "mass"]

D_P = 1.0e-3       # m
RHO_P = 2500.0     # kg/m^3
E_N = 0.9
DT = 2.5e-6        # s
SKIN = 2.0e-4      # neighbor skin [m]; LIGGGHTS/LAMMPS only remap periodic images and
                   # only move atoms back into the box at re-neighboring, so dumped
                   # coordinates can lie outside the periodic box by up to ~SKIN/2


def open_text(path):
    return gzip.open(path, "rt") if path.endswith(".gz") else open(path, "r")


def read_dump(path):
    """Parse a LAMMPS/LIGGGHTS text dump (dump custom) into a list of frames."""
    frames = []
    with open_text(path) as f:
        lines = f.read().splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].startswith("ITEM: TIMESTEP"):
            raise ValueError("unexpected line %d: %r" % (i, lines[i]))
        step = int(lines[i + 1])
        assert lines[i + 2].startswith("ITEM: NUMBER OF ATOMS")
        n = int(lines[i + 3])
        hdr = lines[i + 4].split()
        assert hdr[:3] == ["ITEM:", "BOX", "BOUNDS"]
        flags = hdr[3:6]
        bounds = np.array([[float(v) for v in lines[i + 5 + k].split()[:2]] for k in range(3)])
        cols_hdr = lines[i + 8].split()
        assert cols_hdr[:2] == ["ITEM:", "ATOMS"]
        cols = cols_hdr[2:]
        data = np.array([l.split() for l in lines[i + 9:i + 9 + n]], dtype=float)
        frames.append(dict(step=step, n=n, flags=flags, bounds=bounds, cols=cols, data=data))
        i += 9 + n
    return frames


def min_pair_distance(x, box_len, periodic, chunk=400):
    """Smallest centre-centre distance (minimum image in periodic dims)."""
    n = len(x)
    best = np.inf
    for a in range(0, n, chunk):
        d = x[a:a + chunk, None, :] - x[None, :, :]
        for k in range(3):
            if periodic[k]:
                d[..., k] -= box_len[k] * np.round(d[..., k] / box_len[k])
        r2 = np.einsum("ijk,ijk->ij", d, d)
        idx = np.arange(a, min(a + chunk, n))
        r2[idx - a, idx] = np.inf
        best = min(best, r2.min())
    return np.sqrt(best)


def common_checks(name, frames):
    print("=" * 78)
    print("%s: %d frames" % (name, len(frames)))
    steps = [fr["step"] for fr in frames]
    print("timesteps:", steps)
    ns = sorted(set(fr["n"] for fr in frames))
    print("N per frame:", ns)
    cols = frames[0]["cols"]
    print("columns:", " ".join(cols), "(as expected)" if cols == EXPECTED_COLS else "(UNEXPECTED)")
    print("box bounds flags:", " ".join(frames[0]["flags"]))
    ok = True
    for fr in frames:
        c = {k: j for j, k in enumerate(fr["cols"])}
        d = fr["data"]
        ids = d[:, c["id"]].astype(int)
        if len(np.unique(ids)) != fr["n"]:
            print("  step %d: duplicate ids!" % fr["step"]); ok = False
        r = d[:, c["radius"]]
        m = d[:, c["mass"]]
        m_exp = RHO_P * np.pi / 6 * D_P ** 3
        if not (np.allclose(r, D_P / 2, rtol=1e-5) and np.allclose(m, m_exp, rtol=1e-4)):
            print("  step %d: radius/mass not as expected" % fr["step"]); ok = False
        if not np.all(np.isfinite(d)):
            print("  step %d: non-finite values" % fr["step"]); ok = False
    c = {k: j for j, k in enumerate(cols)}
    print("radius = %g m, mass = %g kg (expected %g)" % (
        frames[0]["data"][0, c["radius"]], frames[0]["data"][0, c["mass"]], RHO_P * np.pi / 6 * D_P ** 3))
    return ok


def frame_arrays(fr):
    c = {k: j for j, k in enumerate(fr["cols"])}
    d = fr["data"]
    x = d[:, [c["x"], c["y"], c["z"]]]
    v = d[:, [c["vx"], c["vy"], c["vz"]]]
    return x, v, d[:, c["radius"]]


def theta_of(v):
    dv = v - v.mean(axis=0)
    comp = (dv ** 2).mean(axis=0)
    return comp.mean(), comp


def check_bed(path, t_vib_start=0.30, amp=1.25e-3, freq=40.0):
    frames = read_dump(path)
    ok = common_checks("BED  " + os.path.relpath(path, HERE), frames)
    b = frames[0]["bounds"]
    L = b[:, 1] - b[:, 0]
    vp = np.pi / 6 * D_P ** 3
    print("box: x [%g, %g]  y [%g, %g] (periodic)  z [%g, %g]" % tuple(b.ravel()))
    print("floor: z_f(t) = A sin(2 pi f (t - %.2f s)), A = %g m, f = %g Hz, Gamma = %.2f"
          % (t_vib_start, amp, freq, amp * (2 * np.pi * freq) ** 2 / 9.81))
    zbins = np.arange(0.0, 0.0301, 0.002)
    print("\n step      t[s]  phase  z_floor   zmin-r    zmax+r   z_cm[mm]  theta[m2/s2]   "
          "theta_x     theta_y     theta_z   <v>z[m/s]  min r_ij/d")
    profs, tprofs = [], []
    max_wall_ovl = 0.0
    for fr in frames:
        x, v, r = frame_arrays(fr)
        t = fr["step"] * DT
        ph = ((t - t_vib_start) * freq) % 1.0
        zf = amp * np.sin(2 * np.pi * freq * (t - t_vib_start)) if t >= t_vib_start else 0.0
        tol = 0.05 * D_P      # allowed wall overlap (soft contacts: max ~0.02 d at 1 m/s)
        inside = (np.all(x[:, 0] - r >= b[0, 0] - tol) and np.all(x[:, 0] + r <= b[0, 1] + tol)
                  and np.all(x[:, 1] >= b[1, 0] - SKIN / 2) and np.all(x[:, 1] < b[1, 1] + SKIN / 2)
                  and np.all(x[:, 2] - r >= zf - tol) and np.all(x[:, 2] + r <= b[2, 1] + tol))
        max_wall_ovl = max(max_wall_ovl, b[0, 0] - (x[:, 0] - r).min(), (x[:, 0] + r).max() - b[0, 1],
                           zf - (x[:, 2] - r).min())
        if not inside:
            ok = False
            print("  step %d: particle outside the box / below the floor!" % fr["step"])
        th, comp = theta_of(v)
        dmin = min_pair_distance(x, L, [False, True, False])
        print("%7d  %7.4f  %5.3f  %+.2e  %.2e  %.2e  %7.3f  %.4e  %.4e  %.4e  %.4e  %+.2e  %.4f" % (
            fr["step"], t, ph, zf, (x[:, 2] - r).min(), (x[:, 2] + r).max(), 1e3 * x[:, 2].mean(),
            th, comp[0], comp[1], comp[2], v[:, 2].mean(), dmin / D_P))
        h, _ = np.histogram(x[:, 2], bins=zbins)
        profs.append(h * vp / (L[0] * L[1] * np.diff(zbins)))
        tp = []
        for k in range(len(zbins) - 1):
            sel = (x[:, 2] >= zbins[k]) & (x[:, 2] < zbins[k + 1])
            tp.append(theta_of(v[sel])[0] if sel.sum() >= 20 else np.nan)
        tprofs.append(tp)
    phi_box = frames[0]["n"] * vp / np.prod(L)
    print("\nsolid fraction over the whole box volume: %.4f (box is mostly empty headroom)" % phi_box)
    print("solid fraction phi(z) of 2-mm slabs (centre-of-sphere binning), per frame; z in mm:")
    print("  z:    " + " ".join("%5.0f" % (1e3 * 0.5 * (zbins[k] + zbins[k + 1])) for k in range(len(zbins) - 1)))
    for fr, p in zip(frames, profs):
        print("%7d " % fr["step"] + " ".join("%5.3f" % q for q in p))
    print("mean    " + " ".join("%5.3f" % q for q in np.mean(profs, axis=0)))
    print("local theta(z) [m^2/s^2] of the same slabs (slab-mean velocity removed, slabs with >= 20 particles),"
          " mean over frames:")
    tprofs = np.array(tprofs)
    tmean = [np.nanmean(col) if np.any(np.isfinite(col)) else np.nan for col in tprofs.T]
    print("        " + " ".join("%5.3f" % q if np.isfinite(q) else "    -" for q in tmean))
    print("largest particle-wall overlap (side walls / floor): %.3g m = %.4f d" % (max_wall_ovl, max_wall_ovl / D_P))
    # decorrelation between successive frames (same particle id; dumps are sorted by id)
    print("successive-frame decorrelation: corr(v_i(t), v_i(t+dt_frame)) per component, mean |dx| / d")
    for f0, f1 in zip(frames[:-1], frames[1:]):
        x0, v0, _ = frame_arrays(f0)
        x1, v1, _ = frame_arrays(f1)
        dx = x1 - x0
        dx[:, 1] -= L[1] * np.round(dx[:, 1] / L[1])
        cc = [np.corrcoef(v0[:, k], v1[:, k])[0, 1] for k in range(3)]
        print("  %7d -> %7d: corr = %+.3f %+.3f %+.3f   <|dx|>/d = %.2f" % (
            f0["step"], f1["step"], cc[0], cc[1], cc[2], np.linalg.norm(dx, axis=1).mean() / D_P))
    vstd = np.std(np.concatenate([frame_arrays(fr)[1] for fr in frames]), axis=0)
    print("velocity std over all frames (x, y, z): %s m/s -> non-trivial: %s" % (
        np.array2string(vstd, precision=4), bool(np.all(vstd > 1e-3))))
    return ok and bool(np.all(vstd > 1e-3))


def check_hcs(path):
    frames = read_dump(path)
    ok = common_checks("HCS  " + os.path.relpath(path, HERE), frames)
    b = frames[0]["bounds"]
    L = b[:, 1] - b[:, 0]
    n = frames[0]["n"]
    phi = n * np.pi / 6 * D_P ** 3 / np.prod(L)
    print("box: [%g, %g]^3, fully periodic; solid fraction phi = %.4f (all frames)" % (b[0, 0], b[0, 1], phi))
    print("\n step      t[s]   theta[m2/s2]  theta_x     theta_y     theta_z     |<v>|[m/s]   a2     min r_ij/d")
    ts, ths = [], []
    max_exc = 0.0
    for fr in frames:
        x, v, r = frame_arrays(fr)
        t = fr["step"] * DT
        exc = max(0.0, (b[:, 0] - x).max(), (x - b[:, 1]).max())
        max_exc = max(max_exc, exc)
        inside = exc <= SKIN / 2
        if not inside:
            ok = False
            print("  step %d: particle outside the periodic box!" % fr["step"])
        th, comp = theta_of(v)
        c2 = ((v - v.mean(0)) ** 2).sum(1)
        a2 = 0.6 * (c2 ** 2).mean() / c2.mean() ** 2 - 1.0     # Sonine coefficient, 3D
        dmin = min_pair_distance(x, L, [True, True, True])
        print("%7d  %7.4f  %.4e  %.4e  %.4e  %.4e  %.2e  %+.4f  %.4f" % (
            fr["step"], t, th, comp[0], comp[1], comp[2], np.linalg.norm(v.mean(0)), a2, dmin / D_P))
        ts.append(t); ths.append(th)
    ts, ths = np.array(ts), np.array(ths)
    print("largest excursion of a (not yet re-wrapped) coordinate outside the periodic box: %.3g m "
          "(= %.3f d; limit SKIN/2 = %.3g m) -> wrap with x mod L before binning" % (max_exc, max_exc / D_P, SKIN / 2))
    # Haff: sqrt(theta0/theta) - 1 = t/tau  -> least squares through the origin
    y = np.sqrt(ths[0] / ths) - 1.0
    tau = (ts ** 2).sum() / (ts * y).sum()
    g0 = (1 - phi / 2) / (1 - phi) ** 3
    tau_th = 1.0 / ((1 - E_N ** 2) * 4 * phi * g0 * np.sqrt(ths[0] / np.pi) / D_P)
    print("\nHaff fit theta = theta0/(1+t/tau)^2: tau = %.4g s; Enskog estimate "
          "1/tau = (1-e^2) 4 phi g0 sqrt(theta0/pi)/d = %.4g s (g0 = %.3f, Carnahan-Starling)"
          % (tau, tau_th, g0))
    print(" t[s]     theta/theta_Haff(fit)  theta/theta_Haff(Enskog)")
    for t, th in zip(ts, ths):
        print(" %.4f   %.4f                 %.4f" % (t, th / (ths[0] / (1 + t / tau) ** 2),
                                                     th / (ths[0] / (1 + t / tau_th) ** 2)))
    dec = bool(np.all(np.diff(ths) < 0))
    print("theta strictly decreasing: %s; theta_end/theta_0 = %.4g" % (dec, ths[-1] / ths[0]))
    return ok and dec


def find(sub, stem):
    for cand in (stem, stem + ".gz"):
        p = os.path.join(HERE, sub, cand)
        if os.path.exists(p):
            return p
    raise FileNotFoundError(os.path.join(HERE, sub, stem))


if __name__ == "__main__":
    ok_bed = check_bed(find("bed", "dump.bed.liggghts"))
    ok_hcs = check_hcs(find("hcs", "dump.hcs.liggghts"))
    print("=" * 78)
    print("bed checks: %s   hcs checks: %s" % ("OK" if ok_bed else "FAILED", "OK" if ok_hcs else "FAILED"))
    sys.exit(0 if (ok_bed and ok_hcs) else 1)
