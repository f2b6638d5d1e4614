"""Input scripts for LIGGGHTS-PUBLIC 3.8.0 and LAMMPS from a scene set-up (SI units).

Both engines use the linear spring-dashpot (Hooke) normal force with the
damping of :func:`neqdiag.scenes.contact.hooke_damping`:

- LAMMPS: ``pair_style granular`` with ``hooke k_n gamma_n ... damping
  velocity`` (gamma_n in kg/s), and the wall value for m* = m on walls;
- LIGGGHTS: ``model hooke`` from material constants, with Young's modulus
  chosen so that its k_n formula (data/bed/README.md) gives the requested
  stiffness; LIGGGHTS derives the damping per contact from e itself.

Friction is off by default (tangential force exactly zero); with friction
mu > 0 a linear tangential spring k_t = 2/7 k_n with Coulomb cap mu F_n is
used. Dumps are written at the set-up's ``dump_steps`` by short
``dump``/``run 0``/``undump`` blocks, which both engines accept.
"""

import numpy as np

from ..errors import NeqdiagError

__all__ = ["lammps_script", "liggghts_script", "floor_stl", "liggghts_youngs_modulus", "DUMP_COLUMNS"]

DUMP_COLUMNS = "id type x y z vx vy vz radius mass"
POISSON = 0.3
V_CHAR = 1.0


def _g(x):
    return f"{float(x):.10g}"


def _dump_blocks(steps, name, start=0, time=False):
    """Dump blocks. ``time`` would add ITEM: TIME (LAMMPS only), which LAMMPS writes before
    ITEM: TIMESTEP, where the format sniffer of neqdiag.io does not look yet: off, and the
    times are in scene.json (step x dt)."""
    lines, now = [], start
    extra = " time yes" if time else ""
    for s in steps:
        if s < now:
            raise NeqdiagError(f"dump steps must increase, got {steps}")
        if s > now:
            lines.append(f"run {s - now}")
        lines += [f"dump d all custom 1 {name} {DUMP_COLUMNS}", f"dump_modify d sort id append yes{extra}",
                  "run 0", "undump d"]
        now = s
    return lines, now


# ---------------------------------------------------------------- LAMMPS
def _lammps_contact(c, mu, wall=False):
    gamma = c["gamma_n_wall"] if wall else c["gamma_n"]
    tang = (f"tangential linear_history {_g(c['k_t'])} 0.0 {_g(mu)}" if mu > 0
            else "tangential linear_nohistory 0.0 0.0")
    return f"hooke {_g(c['k_n'])} {_g(gamma)} {tang} damping velocity"


def _lammps_head(s, boundary, region):
    c = s["contact"]
    return [
        f"# neqdiag scene '{s['scene']}' for LAMMPS (units si); written by neqdiag.scenes",
        "units si", "atom_style sphere", "atom_modify map array", f"boundary {boundary}",
        "newton off", "comm_modify vel yes", region, "create_box 1 box",
        f"neighbor {_g(0.3 * s['particles']['d_p'])} bin", "neigh_modify delay 0 every 1 check yes",
        "pair_style granular", f"pair_coeff * * {_lammps_contact(c, s['particles']['friction'])}",
        f"timestep {_g(c['dt'])}",
    ]


def _lammps_insert(s, region="NULL", sigma=0.0):
    p = s["particles"]
    d = p["d_p"]
    seed = s.get("seed", 12345)
    lines = [f"create_atoms 1 random {s['n_particles']} {seed} {region} overlap {_g(d)} maxtry 1000",
             f"set type 1 diameter {_g(d)} density {_g(p['rho_p'])}"]
    if sigma > 0:
        lines += [f"variable v{a} atom normal(0.0,{_g(sigma)},{seed + k + 1})" for k, a in enumerate("xyz")]
        lines += ["velocity all set v_vx v_vy v_vz", "velocity all zero linear"]
    return lines


def _lammps_hcs(s):
    L = s["box"][0][1]
    lines = _lammps_head(s, "p p p", f"region box block 0 {_g(L)} 0 {_g(L)} 0 {_g(L)} units box")
    lines += _lammps_insert(s, sigma=np.sqrt(s["theta0"]))
    lines += ["fix integ all nve/sphere", "thermo_style custom step time atoms ke",
              "thermo_modify norm no lost error", "thermo 1000"]
    lines += _dump_blocks(s["dump_steps"], "dump.hcs")[0]
    return lines


def _lammps_shear(s):
    L = s["box"][0][1]
    gd = s["shear_rate"]
    d = s["particles"]["d_p"]
    lines = _lammps_head(s, "p p p", f"region box prism 0 {_g(L)} 0 {_g(L)} 0 {_g(L)} 0 0 0 units box")
    # start from theta = (d gamma_dot)^2, well below the predicted steady state, on the linear profile
    lines += _lammps_insert(s, sigma=d * gd)
    lines += [f"velocity all ramp vx {_g(-0.5 * gd * L)} {_g(0.5 * gd * L)} y 0 {_g(L)} sum yes units box",
              "fix integ all nve/sphere",
              f"fix shear all deform 1 xy erate {_g(gd)} remap v flip yes",
              "thermo_style custom step time atoms ke xy", "thermo_modify norm no lost error", "thermo 1000"]
    lines += _dump_blocks(s["dump_steps"], "dump.shear.tri")[0]
    return lines


def _lammps_bed(s):
    (x0, x1), (y0, y1), (z0, z1) = s["box"]
    p, c = s["particles"], s["contact"]
    d = p["d_p"]
    wall = _lammps_contact(c, p["friction"], wall=True)
    lines = _lammps_head(s, "f p f", f"region box block {_g(x0)} {_g(x1)} {_g(y0)} {_g(y1)} {_g(z0)} {_g(z1)} units box")
    lines += [f"region ins block {_g(x0 + 0.6 * d)} {_g(x1 - 0.6 * d)} {_g(y0)} {_g(y1)} {_g(d)} {_g(z1 - d)} units box"]
    lines += _lammps_insert(s, region="ins", sigma=0.05 * np.sqrt(9.81 * d))
    lines += ["fix integ all nve/sphere", f"fix grav all gravity {_g(s['gravity'])} vector 0 0 -1",
              f"fix walls all wall/gran granular {wall} xplane {_g(x0)} {_g(x1)}",
              f"fix ceil all wall/gran granular {wall} zplane NULL {_g(z1)}",
              f"fix floor all wall/gran granular {wall} zplane 0.0 NULL",
              "thermo_style custom step time atoms ke", "thermo_modify norm no lost error", "thermo 5000",
              f"run {s['settle_steps']}", "unfix floor",
              # z_floor = A sin(2 pi f (t - t_settle)), from the end of settling on
              f"fix floor all wall/gran granular {wall} zplane 0.0 NULL wiggle z {_g(s['amplitude'])} "
              f"{_g(1.0 / s['frequency'])}"]
    lines += _dump_blocks(s["dump_steps"], "dump.bed", start=s["settle_steps"])[0]
    return lines


def _lammps_collision(s):
    p, c = s["particles"], s["contact"]
    d, v = p["d_p"], s["speed"]
    lo = s["box"][0][0]
    wall = _lammps_contact(c, p["friction"], wall=True)
    lines = _lammps_head(s, "f f f", f"region box block {_g(lo)} {_g(-lo)} {_g(lo)} {_g(-lo)} {_g(lo)} {_g(-lo)} units box")
    lines += [f"create_atoms 1 single {_g(-d)} 0 0 units box", f"create_atoms 1 single {_g(d)} 0 0 units box",
              f"create_atoms 1 single 0 {_g(3 * d)} {_g(lo + 1.5 * d)} units box",
              f"set atom * diameter {_g(d)} density {_g(p['rho_p'])}",
              f"set atom 1 vx {_g(v)}", f"set atom 2 vx {_g(-v)}", f"set atom 3 vz {_g(-v)}",
              f"fix floor all wall/gran granular {wall} zplane {_g(lo + 0.25 * d)} NULL"]
    lines += _collision_tail(s)
    return lines


def _collision_tail(s):
    return ["fix integ all nve/sphere",
            "variable vx1 equal vx[1]", "variable vz3 equal vz[3]", "variable dx equal x[2]-x[1]",
            "variable z3 equal z[3]", "variable st equal step",
            'fix out all print 1 "${st} ${vx1} ${dx} ${vz3} ${z3}" file collision.txt screen no',
            f"run {s['n_steps']}"]


_LAMMPS = {"hcs": _lammps_hcs, "shear": _lammps_shear, "bed": _lammps_bed, "collision": _lammps_collision}


def lammps_script(setup):
    """The LAMMPS input script (text) of a scene set-up."""
    return "\n".join(_LAMMPS[setup["scene"]](setup)) + "\n"


# -------------------------------------------------------------- LIGGGHTS
def liggghts_youngs_modulus(k_n, d_p, mass):
    r"""Young's modulus that makes LIGGGHTS 3.8.0 ``hooke`` give stiffness k_n [Pa].

    Inverts k_n = 16/15 sqrt(R*) Y* (15 m* V^2 / (16 sqrt(R*) Y*))^(1/5) for a
    particle pair (R* = d_p/4, m* = m/2, V = 1 m/s), with
    Y* = Y / (2 (1 - nu^2)), nu = 0.3 (data/bed/README.md).

    >>> round(float(liggghts_youngs_modulus(1976.5, 1e-3, 1.309e-6)) / 1e7, 3)
    5.0
    """
    r, m = d_p / 4.0, mass / 2.0
    # k_n = a Y*^(4/5) with a = 16/15 sqrt(r) (15 m V^2 / (16 sqrt(r)))^(1/5)
    a = 16.0 / 15.0 * np.sqrt(r) * (15.0 * m * V_CHAR**2 / (16.0 * np.sqrt(r))) ** 0.2
    y_star = (k_n / a) ** 1.25
    return y_star * 2.0 * (1.0 - POISSON**2)


def liggghts_wall_stiffness(y_modulus, d_p, mass):
    """k_n of a LIGGGHTS ``hooke`` particle-wall contact (R* = d_p/2, m* = m) [N/m]."""
    y_star = y_modulus / (2.0 * (1.0 - POISSON**2))
    r = d_p / 2.0
    return 16.0 / 15.0 * np.sqrt(r) * y_star * (15.0 * mass * V_CHAR**2 / (16.0 * np.sqrt(r) * y_star)) ** 0.2


def _liggghts_head(s, region):
    p, c = s["particles"], s["contact"]
    y = liggghts_youngs_modulus(c["k_n"], p["d_p"], p["mass"])
    return [
        f"# neqdiag scene '{s['scene']}' for LIGGGHTS-PUBLIC 3.8.0 (units si); written by neqdiag.scenes",
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si",
        "soft_particles yes",  # the scenes choose k_n, so Y can fall below LIGGGHTS's 5e6 Pa guard
        region, "create_box 1 box",
        f"neighbor {_g(0.3 * p['d_p'])} bin", "neigh_modify delay 0",
        f"fix m1 all property/global youngsModulus peratomtype {_g(y)}",
        f"fix m2 all property/global poissonsRatio peratomtype {POISSON}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 1 {_g(p['restitution'])}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 1 {_g(p['friction'])}",
        f"fix m5 all property/global characteristicVelocity scalar {V_CHAR}",
        f"pair_style gran model hooke tangential {_liggghts_tangential(p)}", "pair_coeff * *",
        f"timestep {_g(c['dt'])}",
    ]


def _liggghts_tangential(p):
    return "history" if p["friction"] > 0 else "no_history tangential_damping off"


def _liggghts_wall(p, geometry):
    """A wall/gran fix body; LIGGGHTS wants the tangential options after the geometry."""
    if p["friction"] > 0:
        return f"model hooke tangential history {geometry}"
    return f"model hooke tangential no_history {geometry} tangential_damping off"


def _liggghts_insert(s, region, sigma, boundary):
    p = s["particles"]
    seeds = [15485863, 15485867, 32452843]  # primes, as LIGGGHTS requires
    return [
        f"fix pts1 all particletemplate/sphere {seeds[0]} atom_type 1 density constant {_g(p['rho_p'])} "
        f"radius constant {_g(0.5 * p['d_p'])}",
        f"fix pdd1 all particledistribution/discrete {seeds[1]} 1 pts1 1.0",
        f"fix ins all insert/pack seed {seeds[2]} distributiontemplate pdd1 maxattempt 1000 insert_every once "
        f"overlapcheck yes all_in yes vel gaussian 0. 0. 0. {_g(sigma)} {_g(sigma)} {_g(sigma)} "
        f"region {region} particles_in_region {s['n_particles']}",
        "fix integ all nve/sphere",
        "thermo_style custom step time atoms ke", "thermo_modify lost error norm no", "thermo 5000",
        "run 1", "unfix ins",
        # insert/pack aborts in periodic boxes in 3.8.0: insert first, then make the box periodic
        f"change_box all boundary {boundary}",
    ]


def _liggghts_hcs(s):
    L = s["box"][0][1]
    lines = _liggghts_head(s, f"region box block 0 {_g(L)} 0 {_g(L)} 0 {_g(L)} units box")
    lines += _liggghts_insert(s, "box", np.sqrt(s["theta0"]), "p p p")
    lines += ["velocity all zero linear", "reset_timestep 0"]
    lines += _dump_blocks(s["dump_steps"], "dump.hcs", time=False)[0]
    return lines


def _liggghts_bed(s):
    (x0, x1), (y0, y1), (z0, z1) = s["box"]
    p = s["particles"]
    d = p["d_p"]
    lines = _liggghts_head(s, f"region box block {_g(x0)} {_g(x1)} {_g(y0)} {_g(y1)} {_g(z0)} {_g(z1)} units box")
    lines += [f"fix wx0 all wall/gran {_liggghts_wall(p, f'primitive type 1 xplane {_g(x0)}')}",
              f"fix wx1 all wall/gran {_liggghts_wall(p, f'primitive type 1 xplane {_g(x1)}')}",
              f"fix wtop all wall/gran {_liggghts_wall(p, f'primitive type 1 zplane {_g(z1)}')}",
              "fix floor all mesh/surface file floor.stl type 1",
              f"fix wfl all wall/gran {_liggghts_wall(p, 'mesh n_meshes 1 meshes floor')}",
              f"fix grav all gravity {_g(s['gravity'])} vector 0.0 0.0 -1.0",
              f"region ins block {_g(x0 + 0.6 * d)} {_g(x1 - 0.6 * d)} {_g(y0 + 0.1 * d)} {_g(y1 - 0.1 * d)} "
              f"{_g(d)} {_g(z1 - d)} units box"]
    lines += _liggghts_insert(s, "ins", 0.05 * np.sqrt(9.81 * d), "f p f")
    lines += [f"run {s['settle_steps'] - 1}",
              f"fix vib all move/mesh mesh floor wiggle amplitude 0. 0. {_g(s['amplitude'])} "
              f"period {_g(1.0 / s['frequency'])}"]
    lines += _dump_blocks(s["dump_steps"], "dump.bed", start=s["settle_steps"], time=False)[0]
    return lines


def _liggghts_collision(s):
    p = s["particles"]
    d, v = p["d_p"], s["speed"]
    lo = s["box"][0][0]
    lines = _liggghts_head(s, f"region box block {_g(lo)} {_g(-lo)} {_g(lo)} {_g(-lo)} {_g(lo)} {_g(-lo)} units box")
    lines += [f"create_atoms 1 single {_g(-d)} 0 0 units box", f"create_atoms 1 single {_g(d)} 0 0 units box",
              f"create_atoms 1 single 0 {_g(3 * d)} {_g(lo + 1.5 * d)} units box",
              f"set atom 1 diameter {_g(d)} density {_g(p['rho_p'])} vx {_g(v)}",
              f"set atom 2 diameter {_g(d)} density {_g(p['rho_p'])} vx {_g(-v)}",
              f"set atom 3 diameter {_g(d)} density {_g(p['rho_p'])} vz {_g(-v)}",
              f"fix floor all wall/gran {_liggghts_wall(p, f'primitive type 1 zplane {_g(lo + 0.25 * d)}')}"]
    lines += _collision_tail(s)
    return lines


_LIGGGHTS = {"hcs": _liggghts_hcs, "bed": _liggghts_bed, "collision": _liggghts_collision}


def liggghts_script(setup):
    """The LIGGGHTS-PUBLIC 3.8.0 input script (text) of a scene set-up.

    Simple shear is LAMMPS only: it needs a triclinic box sheared by
    ``fix deform ... remap v`` (Lees-Edwards), which LIGGGHTS-PUBLIC 3.8.0's
    granular insertion and mesh/wall machinery do not document or support.
    """
    scene = setup["scene"]
    if scene not in _LIGGGHTS:
        raise NeqdiagError(f"scene {scene!r} needs LAMMPS (Lees-Edwards shear: triclinic fix deform "
                           f"remap v); run it with --engine lammps")
    return "\n".join(_LIGGGHTS[scene](setup)) + "\n"


def floor_stl(box):
    """ASCII STL of the floor z = 0 covering the box base (two triangles), for LIGGGHTS."""
    (x0, x1), (y0, y1), _ = box
    tris = [((x0, y0), (x1, y0), (x1, y1)), ((x0, y0), (x1, y1), (x0, y1))]
    out = ["solid floor"]
    for t in tris:
        out += ["  facet normal 0 0 1", "    outer loop"]
        out += [f"      vertex {_g(x)} {_g(y)} 0" for x, y in t]
        out += ["    endloop", "  endfacet"]
    out.append("endsolid floor")
    return "\n".join(out) + "\n"
