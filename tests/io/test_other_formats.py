"""Files in formats no reader takes (tests/data/other_formats, written by LAMMPS and LIGGGHTS) are named in
the error, not met with "cannot tell the file format"."""

import os

import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames

OTHER = os.path.join(os.path.dirname(__file__), "..", "data", "other_formats")


@pytest.mark.parametrize("name,what", [
    ("dump.0.cfg.gz", "a LAMMPS 'dump cfg' file"),
    ("dump.other.dcd", "a DCD trajectory"),
    ("dump.other.xtc", "a GROMACS XTC trajectory"),
    ("mesh.liggghts.stl", "an STL surface mesh"),
    ("gran.data", r"a LAMMPS data file \(read_data's"),  # .data is MercuryDPM's name too: by content
])
def test_files_of_other_dump_styles_are_named(name, what):
    with pytest.raises(NeqdiagError, match=f"{name}: {what} .*not a format neqdiag reads; write the particles "
                                           "with LAMMPS/LIGGGHTS 'dump custom'"):
        list(iter_frames(os.path.join(OTHER, name)))


def test_netcdf3_and_images_are_named(tmp_path):
    """A netCDF-3 file (LAMMPS 'dump netcdf' writes AMBER-convention netCDF) and a PNG, by their magic bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import netCDF4

    nc = tmp_path / "a.nc"
    netCDF4.Dataset(nc, "w", format="NETCDF3_CLASSIC").close()
    png = tmp_path / "a.png"
    plt.figure().savefig(png)
    plt.close("all")
    with pytest.raises(NeqdiagError, match="a netCDF-3 file"):
        list(iter_frames(str(nc)))
    with pytest.raises(NeqdiagError, match="an image"):
        list(iter_frames(str(png)))


def test_a_lammps_data_file_without_its_write_data_line_is_named(tmp_path):
    """A data file written by hand or another tool (its first line a free comment): told by its header's atom
    count and 'xlo xhi' line, also under MercuryDPM's .data name or none of a reader's (probe: "expected a
    MercuryDPM time-step header", or "cannot tell the file format")."""
    text = open(os.path.join(OTHER, "gran.data")).read().split("\n", 1)[1]
    for name in ("bed.data", "data.bed"):
        p = tmp_path / name
        p.write_text("made by a script\n" + text)
        with pytest.raises(NeqdiagError, match=rf"{name}: a LAMMPS data file .*not a format neqdiag reads"):
            list(iter_frames(str(p)))
