"""LAMMPS type labels (``labelmap``; the ``typelabel`` column of ``dump custom``, and ``element``): the types
read by name, real LAMMPS 22Jul2025 dumps of one run written with names and with numbers
(tests/data/lammps_labels/in.labels: glass = type 1, steel = type 2)."""

import os
import warnings

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import write_h5md
from neqdiag.pipeline import analyze

LABELS = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_labels")
NAMES, NUMBERS, YAML = (os.path.join(LABELS, f) for f in ("dump.labels.lammps", "dump.numbers.lammps",
                                                           "dump.labels.yaml"))
KW = dict(cells=(3, 3, 3), restitution=0.9, weighting="mass")


def _quiet(f, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no times in these dumps; sizes from the radius column
        return f(*a, **kw)


def _same(a, b):
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_per_type_densities_by_name_equal_those_by_number():
    """--type-density glass=2500 steel=7800 on the typelabel dump gives the numbers of 1=2500 2=7800 on the
    same run's numeric dump (mass weighting: the masses come from the densities); it was refused
    ('non-numeric value' with --columns type=typelabel, 'no type column' without)."""
    by_name, s1 = _quiet(analyze, NAMES, reader_options={"type_density": {"glass": 2500.0, "steel": 7800.0}}, **KW)
    by_number, s2 = _quiet(analyze, NUMBERS, reader_options={"type_density": {1: 2500.0, 2: 7800.0}}, **KW)
    _same(by_name, by_number)
    assert s1["criteria"] == s2["criteria"]
    mapped, _ = _quiet(analyze, NAMES, reader_options={"columns": {"type": "typelabel"},
                                                       "type_density": {"glass": 2500.0, "steel": 7800.0}}, **KW)
    _same(mapped, by_number)


def test_names_kept_through_h5md_and_numbers_refused(tmp_path):
    """The species' names travel to H5MD (neqdiag_species_names), where they still select the densities;
    a number for a named type is refused (the dump says names, not the labelmap's numbers)."""
    frames = _quiet(lambda: list(iter_frames(NAMES)))
    assert frames[0].attrs["species"] == {"glass": 1, "steel": 2}  # in order of first appearance
    out = tmp_path / "l.h5"
    write_h5md(out, frames)
    dens = {"type_density": {"glass": 2500.0, "steel": 7800.0}}
    h5, _ = _quiet(analyze, str(out), reader_options=dens, **KW)
    text, _ = _quiet(analyze, NAMES, reader_options=dens, **KW)
    _same(h5, text)
    with pytest.raises(NeqdiagError, match=r"--type-density 1=\.\.\.: the file names its species \(glass steel\)"):
        _quiet(analyze, NAMES, reader_options={"type_density": {1: 2500.0}}, **KW)


def test_the_element_column_and_the_slow_path_read_the_names_too(tmp_path, monkeypatch):
    """dump_modify element's 'element' column is read as typelabel is; the numpy path (no C parser) gives
    the same names as the in-place parse."""
    from neqdiag.io import lammps_block

    text = open(NAMES).read().replace(" typelabel ", " element ")
    p = tmp_path / "e.dump"
    p.write_text(text)
    dens = {"type_density": {"glass": 2500.0, "steel": 7800.0}}
    el, _ = _quiet(analyze, str(p), reader_options=dens, **KW)
    monkeypatch.setattr(lammps_block, "HAVE_FAST_PARSER", False)
    slow, _ = _quiet(analyze, str(p), reader_options=dens, **KW)
    ref, _ = _quiet(analyze, NUMBERS, reader_options={"type_density": {1: 2500.0, 2: 7800.0}}, **KW)
    _same(el, ref)
    _same(slow, ref)


def test_lammps_yaml_writes_its_type_labels_empty():
    """LAMMPS 22Jul2025's dump yaml leaves typelabel empty (', ,'): read without the names where they are
    not needed (it was 'data lines do not parse'), refused with the reason where they are."""
    plain, _ = _quiet(analyze, YAML, cells=(3, 3, 3), restitution=0.9)
    ref, _ = _quiet(analyze, NUMBERS, cells=(3, 3, 3), restitution=0.9)
    _same(plain, ref)
    with pytest.raises(NeqdiagError, match=r"the typelabel column holds no values \(LAMMPS 22Jul2025 writes type "
                                           r"labels empty in 'dump yaml'\)"):
        _quiet(analyze, YAML, reader_options={"type_density": {"glass": 2500.0}}, **KW)
