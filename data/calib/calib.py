"""Parse log of in.calib: restitution and contact duration, inferred k_n (numpy only).
Usage: python3 calib.py log.calib DT VIMP"""
import re, sys
import numpy as np
log, dt, v0 = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rows = [l.split() for l in open(log) if re.match(r'^\s+\d+\s+[-\d.e+]+\s+[-\d.e+]+\s+[-\d.e+]+\s+[-\d.e+]+\s+[-\d.e+]+\s*$', l)]
a = np.array(rows, dtype=float)
vx1, dx, vz3, z3 = a[:, 2], a[:, 3], a[:, 4], a[:, 5]
d = 1e-3; m = 2500 * np.pi / 6 * d ** 3; le = np.log(0.9)
tc_pp = (dx < d).sum() * dt
tc_pw = (z3 < -0.004 + d / 2).sum() * dt
for lab, e, tc, ms, ov in (("particle-particle", -vx1[-1] / v0, tc_pp, m / 2, (d - dx.min()) / d),
                           ("particle-wall    ", vz3[-1] / v0, tc_pw, m, (-0.004 + d / 2 - z3.min()) / d)):
    print("%s: e = %.4f  t_c = %.3e s (%d steps)  k_n inferred = m*(pi^2+ln^2 e)/t_c^2 = %.0f N/m  max overlap = %.4f d"
          % (lab, e, tc, round(tc / dt), ms * (np.pi ** 2 + le ** 2) / tc ** 2, ov))
