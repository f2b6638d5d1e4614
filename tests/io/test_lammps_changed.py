"""A text dump that changes while it is read: replaced or shrunk is an error naming the frame; growing is not.

A dump replaced under its name (``mv new.dump d.dump``) or truncated while neqdiag analysed it
ended early as a truncated file would (exit 0, 9 of 20 frames, and a warning "frame 9 is truncated
(4405 of 4405 atom lines)": the room left was measured on the new file at the path). Such a file
now stops the reading with one error, ``FILE, frame K: changed while being read: ...``, whether the
change comes between two frames of one reading, or between the frame index and the reading of the
frames it lists (``--frames``, ``--workers``). A file still being appended to (a running
simulation) keeps reading as far as its complete frames go, and one cut before the reading starts
keeps its truncated-last-frame warning.
"""

import os
import warnings

import pytest

from neqdiag.errors import InputError
from neqdiag.io import iter_frames
from neqdiag.io._stream import ByteStream
from neqdiag.io.lammps import LammpsDumpReader

N = 5  # atoms a frame


def _frame(step, n=N):
    lines = [f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n"
             "0 0.01\n0 0.01\n0 0.01\nITEM: ATOMS id type x y z vx vy vz radius\n"]
    for i in range(n):
        lines.append(f"{i + 1} 1 {0.001 * (i + 1):.4f} 0.005 0.005 0.{i + 1} -0.2 0.05 0.0002\n")
    return "".join(lines).encode()


def _dump(path, steps):
    path.write_bytes(b"".join(_frame(t) for t in steps))
    return str(path)


def _at(steps, k, lines=None):
    """Byte offset of frame ``k`` of a dump of ``steps``, or with ``lines``: 10 bytes into its atom line
    ``lines`` (that many complete)."""
    text = b"".join(_frame(t) for t in steps)
    start = sum(len(_frame(t)) for t in steps[:k])
    if lines is None:
        return start
    at = text.index(b"\n", text.index(b"ITEM: ATOMS", start)) + 1
    for _ in range(lines):
        at = text.index(b"\n", at) + 1
    return at + 10


def _changed(exc, frame):
    msg = str(exc.value)
    assert "changed while being read" in msg, msg
    assert msg.startswith(f"{exc.value.path}, frame {frame}: "), msg
    assert "\n" not in msg


def test_replaced_between_frames(tmp_path):
    """mv of another dump over the one read: an error at the next frame, not the new file's end read as a cut."""
    path = _dump(tmp_path / "d.dump", range(0, 40, 10))
    _dump(tmp_path / "new.dump", [0])  # shorter: the old code found the room for frame 1 on this file
    it = iter(LammpsDumpReader(path))
    assert next(it).timestep == 0
    os.replace(tmp_path / "new.dump", path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not "frame 1 is truncated ... ignoring the incomplete last frame"
        with pytest.raises(InputError) as exc:
            next(it)
    _changed(exc, 1)
    assert "replaced" in str(exc.value)


@pytest.mark.parametrize("cut", ["inside", "between"])
def test_truncated_while_read(tmp_path, cut):
    """A file that shrinks while read (inside a frame, or at a frame's start): an error, not a truncated end."""
    steps = range(0, 40, 10)
    path = _dump(tmp_path / "d.dump", steps)
    size = os.path.getsize(path)
    it = iter(LammpsDumpReader(path))
    assert next(it).timestep == 0
    os.truncate(path, _at(steps, 2, 2 if cut == "inside" else None))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError) as exc:
            list(it)
    _changed(exc, 1)
    assert f"shrank from {size} to" in str(exc.value)


def test_truncated_after_index(tmp_path):
    """A frame that the index found complete and the reading finds cut: a change (``--frames``, ``--workers``
    read the frames the index lists; these were dropped without a word), in both reading paths."""
    steps = range(0, 40, 10)
    path = _dump(tmp_path / "d.dump", steps)
    r = LammpsDumpReader(path)
    infos = r.index()
    os.truncate(path, _at(steps, 2, 2))  # before the reading opens the file: only the index tells
    with pytest.raises(InputError) as exc:
        list(r.read(infos))
    _changed(exc, 2)
    assert "frame 2 was complete (5 atom lines) when the file was indexed; now frame 2 is truncated" \
        in str(exc.value)
    with pytest.raises(InputError) as exc:  # streamed by the same reader, whose index is built
        list(r)
    _changed(exc, 2)
    os.truncate(path, _at(steps, 2))  # cut between frames: frames 2 and 3 are gone
    with pytest.raises(InputError, match="now the file ends before frame 2"):
        list(r.read(infos))


def test_replaced_after_index(tmp_path):
    """An index of a file since replaced (same size, other values) is not used to read the new file."""
    path = _dump(tmp_path / "d.dump", range(0, 40, 10))
    r = LammpsDumpReader(path)
    infos = r.index()
    _dump(tmp_path / "new.dump", range(100, 140, 10))
    os.replace(tmp_path / "new.dump", path)
    with pytest.raises(InputError) as exc:
        list(r.read(infos[1:]))
    _changed(exc, 1)
    assert "since it was indexed" in str(exc.value)


def test_appended_while_read(tmp_path):
    """A run still writing the dump: frames appended during the reading are read, the partial last one is
    warned about as a truncated last frame (no error: the file only grew)."""
    steps = range(0, 50, 10)
    whole = b"".join(_frame(t) for t in steps)
    path = tmp_path / "d.dump"
    path.write_bytes(whole[:_at(steps, 2) + 40])  # frame 2 begun
    it = iter(LammpsDumpReader(str(path)))
    assert next(it).timestep == 0
    with open(path, "ab") as fh:
        fh.write(whole[_at(steps, 2) + 40: _at(steps, 4, 3)])  # frames 2, 3 complete, frame 4 cut in its atoms
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        steps = [s.timestep for s in it]
    assert steps == [10, 20, 30]
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and "frame 4 is truncated (" in msgs[0] and "ignoring the incomplete last frame" in msgs[0]


def test_cut_before_reading_warns(tmp_path):
    """A dump cut before the run starts (a killed job) keeps its warning, in both reading paths."""
    steps = range(0, 30, 10)
    path = tmp_path / "d.dump"
    path.write_bytes(b"".join(_frame(t) for t in steps)[:_at(steps, 2, 2) - 10])  # after 2 atom lines
    for frames in (None, ":"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert [s.timestep for s in iter_frames(str(path), frames=frames)] == [0, 10]
        assert [str(w.message) for w in caught] == [
            f"{path}: frame 2 is truncated (2 of {N} atom lines); ignoring the incomplete last frame"]


def test_cut_short_line_wording(tmp_path):
    """The end of the file inside a short last atom line, where the room left is below NUMBER OF ATOMS lines:
    the block is read, and its cut last line makes it the truncated frame (the old wording counted the lines,
    the cut one too: 'truncated (3 of 3 atom lines)')."""
    head = b"ITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 9\n0 9\n0 9\nITEM: ATOMS id type x y z vx vy vz radius\n"
    short = b"".join(b"%d 1 1 1 1 1 1 1 1\n" % i for i in (1, 2, 3))  # lines of 2 bytes a column
    text = b"ITEM: TIMESTEP\n0\n" + head + short + b"ITEM: TIMESTEP\n10\n" + head + short
    path = tmp_path / "d.dump"
    path.write_bytes(text[:-17])  # frame 1: 2 lines and '3' of the third: room for 2 lines
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert [s.timestep for s in iter_frames(str(path))] == [0]
    msgs = [str(w.message) for w in caught]
    assert msgs == [f"{path}: frame 1 is truncated (its last atom line is incomplete); ignoring the incomplete last frame"], msgs


def test_room_measured_before_growth(tmp_path, monkeypatch):
    """A block that the room left said could not be there, and that was there when its lines were counted (a
    run appending meanwhile), is read, not called truncated with all its lines."""
    path = _dump(tmp_path / "d.dump", range(0, 30, 10))
    monkeypatch.setattr(ByteStream, "max_lines", lambda self, ncols: 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [s.timestep for s in iter_frames(path)] == [0, 10, 20]


def test_a_chdir_while_read_is_no_change(tmp_path, monkeypatch):
    """A relative path and the working directory changed between frames (a notebook's %cd, a library
    caller): the open file is the same, but the check looked at the name in the new directory, where another
    dump of that name was 'another file that has replaced it'. The name is kept from where it was opened."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _dump(tmp_path / "a" / "d.dump", range(0, 40, 10))
    _dump(tmp_path / "b" / "d.dump", [0])
    monkeypatch.chdir(tmp_path / "a")
    it = iter(LammpsDumpReader("d.dump"))
    assert next(it).timestep == 0
    monkeypatch.chdir(tmp_path / "b")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [s.timestep for s in it] == [10, 20, 30]


def test_an_index_of_another_device_is_not_a_replacement(tmp_path):
    """A --scheduler worker on another host reads its own copy of the input (a staged copy, or the same
    file over NFS): another st_dev, so its inode tells nothing and must not be taken for a replacement; on
    the same device another inode is one."""
    import dataclasses

    path = _dump(tmp_path / "d.dump", range(0, 40, 10))
    index = LammpsDumpReader(path).index()
    dev, ino = index[0].inode
    elsewhere = [dataclasses.replace(f, inode=(dev + 1, ino + 1)) for f in index]
    assert [s.timestep for s in LammpsDumpReader(path).read(elsewhere[1:3])] == [10, 20]
    replaced = [dataclasses.replace(f, inode=(dev, ino + 1)) for f in index]
    with pytest.raises(InputError) as exc:
        list(LammpsDumpReader(path).read(replaced[1:3]))
    _changed(exc, 1)
