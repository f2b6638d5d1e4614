"""Structures of a gas-solid bed per frame: bubbles, their edges, the emulsion and the freeboard.

The seed's central claims are about structures (seed 002, section 4, Fig. 1):
I_s is small in the emulsion and even at bubble boundaries and large only at
bubble centres. This module finds the structures on the cell grid so that the
criteria can be pooled per structure.

Definitions (all on the cell grid, one frame at a time)
-------------------------------------------------------
- **Gas fraction** eps_g = 1 - eps_s. A cell is *dilute* when eps_g >
  ``threshold`` (default 0.8, the bubble boundary of seed 003, section on
  Fig. 6), otherwise *dense*. Cells without particles are dilute.
- **Labelling plane.** Axes with one cell are dropped: a pseudo-2D bed (one
  cell over the depth) is labelled in 2D, a bed with several cells along every
  axis in 3D. Connectivity is face-to-face (4 neighbours in 2D, 6 in 3D);
  periodic horizontal axes wrap.
- **Bed and bed surface.** The bed is made of the connected dense regions
  that hold at least ``min_bed_fraction`` (default 0.1) of all dense cells (and
  always the largest one): splashed clusters in the freeboard are small and
  are not part of it. The bed surface of a column (all cells that share the
  horizontal position) is the upper face of the column's highest bed cell;
  a column without a bed cell has its surface at the bottom of the grid.
- **Freeboard**: the cells above the surface of their column, plus the dilute
  cells below it that connect to those through dilute cells (an erupting
  bubble, a channel open to the top). Such open voids are not bubbles: seed 003
  excludes bubbles in contact with the freeboard.
- **Voids**: the other connected dilute regions, all enclosed by the bed.
  A void that cuts every column of the bed (the gap under a vibrated bed in
  flight, a wall-to-wall slug) is a *layer*: its cells are void cells in the
  class map but it is not counted as a bubble. The rest are **bubbles**.
- **Cell classes** (variable ``cell_class``, CF ``flag_values`` /
  ``flag_meanings``): ``bubble_edge`` = void cells with an emulsion cell among
  their 8 (2D) or 26 (3D) neighbours, and emulsion cells with a void cell among
  theirs; ``bubble_interior`` = the other void cells; ``emulsion`` = the other
  dense cells below the surface; ``freeboard`` as above; ``empty`` = cells
  without particles, whatever structure they lie in (their criteria are
  undefined and the seed's p leaves them out). The structure an empty cell lies
  in is kept in ``bubble_label`` and ``bed_surface`` and counted in the summary.

Per bubble: cells, area A [m^2] (2D) or volume V [m^3] (3D), equivalent
diameter D_e = sqrt(4 A / pi) (seed 003) or (6 V / pi)^(1/3), centroid height
(mean height of its cell centres) [m] and the frame.

Height is the axis opposite gravity: ``height_axis`` names it (``'x'``,
``'y'`` or ``'z'``, default ``'z'``, as in the bundled LIGGGHTS beds where
gravity is along -z); the bed lies at the low end of that axis.
"""

from dataclasses import dataclass

import numpy as np
import xarray as xr

from .errors import NeqdiagError
from .grid import AXES
from .stats import CAP, THRESHOLD, CriterionStats, default_edges

__all__ = ["BUBBLE_THRESHOLD", "CLASSES", "class_attrs", "find_structures", "Structures",
           "StructureStats", "equivalent_diameter", "STRUCTURE_KINDS"]

BUBBLE_THRESHOLD = 0.8  # gas fraction at the bubble boundary, seed 003 (Fig. 6) [-]
STRUCTURE_KINDS = ("bubbles",)

# name -> (value, meaning). Values are stable: files keep their meaning.
CLASSES = {
    "empty": (0, "no particle centre in the cell: criteria undefined"),
    "emulsion": (1, "dense cell of the bed (gas fraction <= threshold) away from voids"),
    "bubble_edge": (2, "void cell next to the emulsion, or emulsion cell next to a void (8/26 neighbours)"),
    "bubble_interior": (3, "void cell (gas fraction > threshold, enclosed by the bed) away from the emulsion"),
    "freeboard": (4, "above the bed surface of its column, or a dilute cell open to that region"),
}


def class_attrs(threshold=BUBBLE_THRESHOLD):
    """CF attributes of the ``cell_class`` variable."""
    names = list(CLASSES)
    return {
        "long_name": "structure class of the cell",
        "flag_values": np.array([CLASSES[n][0] for n in names], dtype=np.int32),
        "flag_meanings": " ".join(names),
        "flag_descriptions": "; ".join(f"{n}: {CLASSES[n][1]}" for n in names),
        "bubble_threshold": float(threshold),
        "units": "1",
    }


def equivalent_diameter(size, ndim):
    """Equivalent diameter of a bubble [m].

    ``size`` is its area A [m^2] when ``ndim`` is 2, D_e = sqrt(4 A / pi)
    (seed 003, section on Fig. 6), or its volume V [m^3] when ``ndim`` is 3,
    D_e = (6 V / pi)^(1/3).

    >>> round(float(equivalent_diameter(np.pi * 0.01**2 / 4, 2)), 6)
    0.01
    >>> round(float(equivalent_diameter(np.pi * 0.01**3 / 6, 3)), 6)
    0.01
    """
    if ndim == 2:
        return np.sqrt(4.0 * np.asarray(size) / np.pi)
    if ndim == 3:
        return np.cbrt(6.0 * np.asarray(size) / np.pi)
    raise ValueError(f"ndim must be 2 or 3, got {ndim}")


@dataclass
class Structures:
    """Structures of one frame, on the full (x, y, z) grid.

    ``cell_class`` (int32), ``bubble_label`` (int32; 0 outside bubbles, 1..n
    inside, in the order of ``bubbles``), ``surface`` (height of the bed
    surface per column [m], the height axis dropped), ``bubbles`` (list of
    dicts), ``layers`` (number of voids that cut every column), ``ndim``
    (2 or 3, the labelling dimension), ``plane`` (the labelled axes), and the
    boolean masks ``void`` (bubbles and layers, empty cells included) and
    ``freeboard``.
    """

    cell_class: np.ndarray
    bubble_label: np.ndarray
    surface: np.ndarray
    bubbles: list
    layers: int
    ndim: int
    plane: tuple
    void: np.ndarray
    freeboard: np.ndarray


def _axis_index(height_axis):
    if height_axis is None:
        return 2
    if height_axis not in AXES:
        raise NeqdiagError(f"height axis must be one of x, y, z, got {height_axis!r}")
    return AXES.index(height_axis)


def _plane_axes(shape, h):
    """Axes to label on: those with more than one cell (the height axis first checked)."""
    if shape[h] < 2:
        raise NeqdiagError(f"structures need several cells along the height axis {AXES[h]}, "
                           f"the grid has {shape[h]}")
    axes = tuple(a for a in range(3) if shape[a] > 1)
    if len(axes) < 2:
        raise NeqdiagError(f"structures need a 2-D or 3-D grid, got cells {tuple(shape)}")
    return axes


def _label(mask, wrap):
    """Face-connected components of ``mask``; axes in ``wrap`` are periodic.

    scipy.ndimage.label does not wrap, so labels that meet across a periodic
    face are merged with a connected-components pass over the label graph.
    """
    from scipy import ndimage  # here, not at import: scipy.ndimage costs ~0.2 s of every start-up
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    face = ndimage.generate_binary_structure(mask.ndim, 1)
    lab, n = ndimage.label(mask, structure=face)
    if n == 0 or not wrap:
        return lab, n
    pairs = []
    for a in wrap:
        first, last = np.take(lab, 0, axis=a), np.take(lab, -1, axis=a)
        both = (first > 0) & (last > 0)
        pairs.append(np.stack([first[both], last[both]]))
    pairs = np.concatenate(pairs, axis=1)
    graph = coo_matrix((np.ones(pairs.shape[1]), (pairs[0], pairs[1])), shape=(n + 1, n + 1))
    _, comp = connected_components(graph, directed=False)
    # renumber 1..m in order of first appearance, background stays 0
    used = np.unique(comp[1:])
    remap = np.zeros(comp.max() + 1, dtype=np.int64)
    remap[used] = np.arange(1, used.size + 1)
    table = np.concatenate([[0], remap[comp[1:]]])
    return table[lab], int(used.size)


def _dilate(mask, structure, wrap):
    """Binary dilation; axes in ``wrap`` wrap around, others see False outside."""
    from scipy import ndimage

    if not wrap:
        return ndimage.binary_dilation(mask, structure=structure)
    pad = [(1, 1) if a in wrap else (0, 0) for a in range(mask.ndim)]
    big = np.pad(mask, pad, mode="wrap")
    out = ndimage.binary_dilation(big, structure=structure)
    return out[tuple(slice(1, -1) if a in wrap else slice(None) for a in range(mask.ndim))]


def find_structures(eps_s, count, spacing, *, lo=(0.0, 0.0, 0.0), periodic=(False, False, False),
                    threshold=BUBBLE_THRESHOLD, height_axis="z", min_bed_fraction=0.1):
    """Classify the cells of one frame and find its bubbles.

    Parameters
    ----------
    eps_s : array_like, shape (nx, ny, nz)
        Solid volume fraction per cell [-].
    count : array_like, shape (nx, ny, nz)
        Particle centres per cell [-]; 0 marks empty cells.
    spacing : array_like, 3 floats
        Cell edge lengths (dx, dy, dz) [m].
    lo : array_like, 3 floats
        Lower grid corner [m] (heights are measured in the grid's coordinates).
    periodic : tuple of 3 bool
        Periodic axes; the height axis must not be periodic.
    threshold : float
        Gas fraction above which a cell is dilute, 0 < threshold < 1 [-].
    height_axis : {'x', 'y', 'z'}
        The axis opposite gravity [-].
    min_bed_fraction : float
        Dense regions with at least this share of the dense cells belong to
        the bed [-].

    Returns
    -------
    Structures
        See the module docstring for the definitions.
    """
    eps = np.asarray(eps_s, dtype=np.float64)
    cnt = np.asarray(count)
    if eps.ndim != 3 or cnt.shape != eps.shape:
        raise NeqdiagError(f"eps_s and count must be (nx, ny, nz) arrays of one shape, got "
                           f"{eps.shape} and {cnt.shape}")
    if not 0.0 < threshold < 1.0:
        raise NeqdiagError(f"bubble threshold (gas fraction) must lie in (0, 1), got {threshold}")
    h = _axis_index(height_axis)
    if periodic[h]:
        raise NeqdiagError(f"the height axis {AXES[h]} is periodic: a periodic box has no bed "
                           "to find structures in (drop --structures, or name the height axis)")
    axes = _plane_axes(eps.shape, h)
    # reduced array: labelling axes only, height last
    order = [a for a in axes if a != h] + [h]
    squeeze = tuple(a for a in range(3) if a not in axes)
    red = np.transpose(eps.squeeze(axis=squeeze) if squeeze else eps,
                       [axes.index(a) for a in order])
    wrap = [i for i, a in enumerate(order) if periodic[a]]
    dilute = (1.0 - red) > threshold
    above = _freeboard_above(~dilute, wrap, min_bed_fraction)
    top = above.shape[-1] - np.count_nonzero(above, axis=-1)  # cells below the surface per column
    void_lab, n_void = _label(dilute & ~above, wrap)
    from scipy import ndimage

    full = ndimage.generate_binary_structure(red.ndim, red.ndim)
    face = ndimage.generate_binary_structure(red.ndim, 1)
    near_free = _dilate(above, face, wrap)
    open_ids = np.unique(void_lab[near_free & (void_lab > 0)])
    freeboard = above | np.isin(void_lab, open_ids[open_ids > 0])
    void = (void_lab > 0) & ~freeboard
    emulsion = ~void & ~freeboard
    edge = (void & _dilate(emulsion, full, wrap)) | (emulsion & _dilate(void, full, wrap))
    cls = np.full(red.shape, CLASSES["emulsion"][0], dtype=np.int32)
    cls[void] = CLASSES["bubble_interior"][0]
    cls[edge] = CLASSES["bubble_edge"][0]
    cls[freeboard] = CLASSES["freeboard"][0]

    sp = np.asarray(spacing, dtype=np.float64)
    heights = np.asarray(lo, float)[h] + (np.arange(red.shape[-1]) + 0.5) * sp[h]
    cell_size = float(np.prod(sp[list(axes)]))
    bub_lab, bubbles, layers = _bubbles(void_lab, void, top, heights, cell_size, len(axes))
    # back to (x, y, z)
    inv = np.argsort(order)

    def back(a):
        a = np.transpose(a, inv)
        return np.expand_dims(a, squeeze) if squeeze else a

    cell_class = back(cls)
    cell_class[cnt == 0] = CLASSES["empty"][0]
    surface = np.asarray(lo, float)[h] + top * sp[h]
    surf_full = np.transpose(np.expand_dims(surface, -1), inv)
    surf_full = np.expand_dims(surf_full, squeeze) if squeeze else surf_full
    return Structures(cell_class=cell_class, bubble_label=back(bub_lab).astype(np.int32),
                      surface=np.take(surf_full, 0, axis=h), bubbles=bubbles, layers=layers,
                      ndim=len(axes), plane=tuple(AXES[a] for a in axes),
                      void=back(void), freeboard=back(freeboard))


def _freeboard_above(dense, wrap, min_bed_fraction):
    """Cells above the bed surface of their column (height is the last axis)."""
    lab, n = _label(dense, wrap)
    if n == 0:
        return np.ones(dense.shape, dtype=bool)
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    keep = np.flatnonzero(sizes >= min_bed_fraction * sizes.sum()) + 1
    keep = np.union1d(keep, [int(np.argmax(sizes)) + 1])
    bed = np.isin(lab, keep)
    nz = dense.shape[-1]
    k = np.arange(nz)
    # index of the highest bed cell per column, -1 where the column has none
    top = np.where(bed, k, -1).max(axis=-1)
    return k > top[..., None]


def _bubbles(void_lab, void, top, heights, cell_size, ndim):
    """Relabel enclosed voids as bubbles 1..n; voids that cut every bed column are layers."""
    lab = np.where(void, void_lab, 0)
    n_lab = int(lab.max(initial=0))
    out = np.zeros(lab.shape, dtype=np.int32)
    if n_lab == 0:
        return out, [], 0
    cells = np.bincount(lab.ravel(), minlength=n_lab + 1)
    hsum = np.bincount(lab.ravel(), np.broadcast_to(heights, lab.shape).ravel(), minlength=n_lab + 1)
    # number of distinct columns each void reaches; bed columns are those with top > 0
    col = np.broadcast_to(np.arange(top.size).reshape(top.shape)[..., None], lab.shape)
    inside = lab > 0
    pairs = np.unique(np.stack([lab[inside], col[inside]]), axis=1)
    reach = np.bincount(pairs[0], minlength=n_lab + 1)
    is_layer = reach >= np.count_nonzero(top > 0)
    bubbles, new = [], np.zeros(n_lab + 1, dtype=np.int32)
    for i in np.flatnonzero(cells[1:]) + 1:
        if is_layer[i]:
            continue
        size = int(cells[i]) * cell_size
        new[i] = len(bubbles) + 1
        bubbles.append({
            "cells": int(cells[i]),
            ("area_m2" if ndim == 2 else "volume_m3"): size,
            "d_eq_m": float(equivalent_diameter(size, ndim)),
            "centroid_height_m": float(hsum[i] / cells[i]),
        })
    out[...] = new[lab]
    layers = int(np.count_nonzero(is_layer[1:] & (cells[1:] > 0)))
    return out, bubbles, layers


# -- statistics pooled over frames ----------------------------------------------------------

_PARTS = ("I_s_T", "I_s_vel", "I_s_e")


def _grid_of(fields):
    """Spacing, lower corner and periodicity of a binned Dataset (from its coords and attrs)."""
    sp = np.asarray(fields.attrs["cell_size_m"], dtype=np.float64)
    lo = np.array([float(fields[a].values[0]) - 0.5 * sp[i] for i, a in enumerate(AXES)])
    per = tuple(bool(p) for p in np.atleast_1d(fields.attrs.get("periodic", (0, 0, 0))))
    return sp, lo, per


class StructureStats:
    """Find structures frame by frame and pool the criteria per cell class.

    Parameters
    ----------
    criteria : list of str
        Criteria whose statistics are split by class.
    threshold, cap : float
        Validity threshold and PDF cap of the seed [-].
    bubble_threshold : float
        Gas fraction above which a cell is dilute (default 0.8) [-].
    height_axis : {'x', 'y', 'z'}, optional
        Axis opposite gravity; default ``'z'``.
    height_edges : array_like, optional
        Bin edges [m] for bubble statistics against height; default 10 equal
        bins from the bottom of the grid to the highest bed surface seen.
    min_bed_fraction : float
        See :func:`find_structures`.
    """

    def __init__(self, criteria, *, threshold=THRESHOLD, cap=CAP, bubble_threshold=BUBBLE_THRESHOLD,
                 height_axis=None, height_edges=None, min_bed_fraction=0.1):
        if not 0.0 < bubble_threshold < 1.0:
            raise NeqdiagError(f"bubble threshold (gas fraction) must lie in (0, 1), got {bubble_threshold}")
        self.criteria = list(criteria)
        self.bubble_threshold = float(bubble_threshold)
        self.height_axis = height_axis or "z"
        _axis_index(self.height_axis)
        self.height_edges = None if height_edges is None else np.asarray(height_edges, float)
        self.min_bed_fraction = float(min_bed_fraction)
        self.stats = {c: {k: CriterionStats(threshold=threshold, cap=cap) for k in CLASSES}
                      for c in self.criteria}
        self.cap = cap
        self.share_edges = default_edges(cap, per_decade=2)
        nb = self.share_edges.size - 1
        self.shares = {k: {"n": np.zeros(nb, np.int64), **{p: np.zeros(nb) for p in _PARTS},
                           "nonfinite": 0} for k in CLASSES}
        self.cells = dict.fromkeys(CLASSES, 0)
        self.empty_in = {"void": 0, "freeboard": 0, "emulsion": 0}
        self.freeboard_particles, self.freeboard_solid_cells, self.particles, self.layers = 0, 0, 0, 0
        self.bubbles, self.per_frame, self.max_surface = [], [], -np.inf
        self.frames, self.ndim, self.plane, self.bottom = 0, None, None, None

    def add(self, fields, crit=None):
        """Add one frame; return its structure variables (``cell_class``, ``bubble_label``,
        ``bed_surface``) as a Dataset.

        ``fields`` is the frame's binned Dataset (from :func:`neqdiag.bin_particles`,
        with attrs ``cell_size_m`` and ``periodic``); ``crit`` holds its criteria,
        by default ``fields`` itself (the merged frame of the pipeline).
        """
        crit = fields if crit is None else crit
        sp, lo, per = _grid_of(fields)
        count = fields["count"].values
        s = find_structures(fields["eps_s"].values, count, sp, lo=lo, periodic=per,
                            threshold=self.bubble_threshold, height_axis=self.height_axis,
                            min_bed_fraction=self.min_bed_fraction)
        h = _axis_index(self.height_axis)
        self.ndim, self.plane, self.bottom = s.ndim, s.plane, float(lo[h])
        solids = count > 0
        masks = {k: s.cell_class == v for k, (v, _) in CLASSES.items()}
        for name, per_class in self.stats.items():
            vals = crit[name].values
            for k, st in per_class.items():
                st.add(vals[masks[k]], solids[masks[k]])
        if all(p in crit for p in ("I_s",) + _PARTS):
            self._add_shares(crit, s.cell_class, solids)
        for k, (v, _) in CLASSES.items():
            self.cells[k] += int(np.count_nonzero(s.cell_class == v))
        empty = ~solids
        self.empty_in["void"] += int(np.count_nonzero(empty & s.void))
        self.empty_in["freeboard"] += int(np.count_nonzero(empty & s.freeboard))
        self.empty_in["emulsion"] += int(np.count_nonzero(empty & ~s.void & ~s.freeboard))
        self.freeboard_particles += int(count[s.freeboard].sum())
        self.freeboard_solid_cells += int(np.count_nonzero(solids & s.freeboard))
        self.particles += int(count.sum())
        self.layers += s.layers
        self.max_surface = max(self.max_surface, float(s.surface.max()))
        for b in s.bubbles:
            self.bubbles.append({"frame": self.frames, **b})
        self.per_frame.append(len(s.bubbles))
        self.frames += 1
        return self._frame_vars(fields, s, h)

    def _add_shares(self, crit, cls, solids):
        total = crit["I_s"].values
        for k, (v, _) in CLASSES.items():
            m = (cls == v) & solids
            t = total[m]
            ok = np.isfinite(t) & (t > 0)
            acc = self.shares[k]
            acc["nonfinite"] += int(np.count_nonzero(~ok))
            b = np.clip(np.digitize(np.minimum(t[ok], self.cap), self.share_edges) - 1,
                        0, self.share_edges.size - 2)
            acc["n"] += np.bincount(b, minlength=acc["n"].size)
            for p in _PARTS:
                acc[p] += np.bincount(b, crit[p].values[m][ok] / t[ok], minlength=acc["n"].size)

    def _frame_vars(self, fields, s, h):
        dims = AXES
        sdims = tuple(a for i, a in enumerate(AXES) if i != h)
        return xr.Dataset(
            {
                "cell_class": (dims, s.cell_class, class_attrs(self.bubble_threshold)),
                "bubble_label": (dims, s.bubble_label, {
                    "long_name": "bubble number within the frame (0: not in a counted bubble)",
                    "units": "1"}),
                "bed_surface": (sdims, s.surface, {
                    "long_name": f"bed surface height ({AXES[h]}) per column: upper face of the "
                                 "column's highest bed cell", "units": "m"}),
            },
            coords={a: fields[a] for a in AXES},
        )

    def attrs(self):
        """Global attributes recording the structure options."""
        return {"structures": "bubbles", "bubble_threshold": self.bubble_threshold,
                "height_axis": self.height_axis}

    def bubble_table(self):
        """The bubbles of all frames as a Dataset along the dimension ``bubble``."""
        b = self.bubbles
        two = self.ndim == 2
        size_name, size_key = ("bubble_area", "area_m2") if two else ("bubble_volume", "volume_m3")
        plane = "".join(self.plane or ())
        table = {
            "bubble_frame": (np.array([x["frame"] for x in b], np.int32),
                             {"long_name": "frame index of the bubble", "units": "1"}),
            size_name: (np.array([x[size_key] for x in b], float),
                        {"long_name": f"bubble area in the {plane} plane" if two else "bubble volume",
                         "units": "m2" if two else "m3"}),
            "bubble_d_eq": (np.array([x["d_eq_m"] for x in b], float),
                            {"long_name": "equivalent bubble diameter "
                                          + ("sqrt(4 A / pi)" if two else "(6 V / pi)^(1/3)"),
                             "units": "m"}),
            "bubble_height": (np.array([x["centroid_height_m"] for x in b], float),
                              {"long_name": f"bubble centroid height ({self.height_axis})", "units": "m"}),
            "bubble_cells": (np.array([x["cells"] for x in b], np.int32),
                             {"long_name": "cells in the bubble", "units": "1"}),
        }
        return xr.Dataset({k: ("bubble", v, a) for k, (v, a) in table.items()})

    def by_class(self, name):
        """Per-class p, counts and PDF of one criterion (for ``criteria.<name>.by_class``)."""
        return {k: st.summary() for k, st in self.stats[name].items()}

    def summary(self):
        """The ``structures`` block of the JSON summary."""
        return {
            "kind": "bubbles",
            "bubble_threshold": self.bubble_threshold,
            "height_axis": self.height_axis,
            "labelling": {"dims": self.ndim, "plane": list(self.plane or ()), "connectivity": "face"},
            "definitions": {k: v for k, (_, v) in CLASSES.items()}
            | {"bed_surface": "per column: upper face of the highest cell of the bed (the connected "
                              f"regions with gas fraction <= threshold holding >= {self.min_bed_fraction:g} "
                              "of the dense cells, and the largest one)",
               "bubble": "enclosed connected region with gas fraction > threshold, not touching the "
                         "freeboard and not cutting every bed column (those are layers)"},
            "classes": {k: {"value": v, "cells": self.cells[k]} for k, (v, _) in CLASSES.items()},
            "empty_cells_in": dict(self.empty_in),
            "freeboard": {"particles": self.freeboard_particles,
                          "particle_share": self.freeboard_particles / self.particles if self.particles else None,
                          "cells_with_solids": self.freeboard_solid_cells},
            "layers": self.layers,
            "bubbles": self._bubble_summary(),
            "I_s_shares": self._share_summary(),
        }

    def _bubble_summary(self):
        d = np.array([b["d_eq_m"] for b in self.bubbles], float)
        z = np.array([b["centroid_height_m"] for b in self.bubbles], float)
        edges = self.height_edges
        if edges is None and self.frames and self.max_surface > self.bottom:
            edges = np.linspace(self.bottom, self.max_surface, 11)
        out = {"count": len(self.bubbles), "per_frame": list(self.per_frame),
               "mean_d_eq_m": float(d.mean()) if d.size else None, "list": self.bubbles}
        if edges is None:
            out["vs_height"] = None
            return out
        idx = np.digitize(z, edges) - 1
        inside = (idx >= 0) & (idx < edges.size - 1)
        n = np.bincount(idx[inside], minlength=edges.size - 1)
        sums = np.bincount(idx[inside], d[inside], minlength=edges.size - 1)
        out["vs_height"] = {
            "edges_m": edges.tolist(),
            "count": n.tolist(),
            "count_per_frame": (n / self.frames).tolist(),
            "mean_d_eq_m": [float(s / k) if k else None for s, k in zip(sums, n)],
            "outside": int(np.count_nonzero(~inside)),
        }
        return out

    def _share_summary(self):
        out = {"edges": self.share_edges.tolist(),
               "note": "mean of I_s_part / I_s over the cells of each I_s bin (seed 002 Fig. 2d), "
                       "per class; cells with non-finite or zero I_s are left out and counted"}
        for k, acc in self.shares.items():
            n = acc["n"]
            tot = int(n.sum())
            out[k] = {
                "cells": n.tolist(),
                "nonfinite": acc["nonfinite"],
                "share": {p: [float(s / c) if c else None for s, c in zip(acc[p], n)] for p in _PARTS},
                "mean_share": {p: float(acc[p].sum() / tot) if tot else None for p in _PARTS},
            }
        return out
