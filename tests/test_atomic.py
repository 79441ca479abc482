"""Tests of the atomic outputs: files and folders replaced whole or not at all.

Each failure case checks three things: the exception propagates, the old
output is exactly as it was, and no temporary file or folder is left beside it.
"""

import os
import stat
import sys

import pytest

from crashctl.io import atomic
from crashctl.io.atomic import atomic_file, replace_folder, savefig, write_bytes, write_text

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="POSIX permission bits")


class Boom(Exception):
    pass


def names(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def mode_of(path):
    return stat.S_IMODE(path.stat().st_mode)


# ---------------------------------------------------------------------------
# atomic_file, write_text, write_bytes

def test_new_file(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_file(target) as fh:
        fh.write("hello\n")
        # nothing at the target until the block ends
        assert not target.exists()
        assert len(names(tmp_path)) == 1 and names(tmp_path)[0].startswith(".out.txt.")
    assert target.read_text() == "hello\n"
    assert names(tmp_path) == ["out.txt"]


def test_replaces_existing_file(tmp_path):
    target = write_text(tmp_path / "out.txt", "old")
    assert write_text(target, "new") == target
    assert target.read_text() == "new" and names(tmp_path) == ["out.txt"]


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt])
def test_failure_keeps_old_file(tmp_path, error):
    target = write_text(tmp_path / "out.txt", "old")
    with pytest.raises(error):
        with atomic_file(target) as fh:
            fh.write("partial")
            fh.flush()
            raise error()
    assert target.read_text() == "old"
    assert names(tmp_path) == ["out.txt"]


def test_failure_without_old_file(tmp_path):
    with pytest.raises(Boom):
        with atomic_file(tmp_path / "out.bin", "wb") as fh:
            fh.write(b"partial")
            raise Boom()
    assert names(tmp_path) == []


def test_failing_rename_removes_temporary_file(tmp_path):
    (tmp_path / "out").mkdir()
    with pytest.raises(OSError):
        write_text(tmp_path / "out", "cannot replace a folder")
    assert names(tmp_path) == ["out"]


def test_text_options(tmp_path):
    target = tmp_path / "t.csv"
    write_text(target, "a,ü\n", encoding="latin-1", newline="\r\n")
    assert target.read_bytes() == b"a,\xfc\r\n"
    write_text(target, "a\r\nb\n", newline="")
    assert target.read_bytes() == b"a\r\nb\n"
    assert write_text(target, "µ").read_bytes() == "µ".encode("utf-8")


def test_bytes(tmp_path):
    target = write_bytes(tmp_path / "b.bin", b"\x00\xff")
    assert target.read_bytes() == b"\x00\xff"
    write_bytes(target, bytearray(b"12"))
    assert target.read_bytes() == b"12"


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        with atomic_file(tmp_path / "x", "a"):
            pass
    with pytest.raises(ValueError, match="binary"):
        with atomic_file(tmp_path / "x", "wb", encoding="utf-8"):
            pass
    with pytest.raises(ValueError, match="does not name"):
        write_text(tmp_path / "..", "x")
    assert names(tmp_path) == []


def test_missing_folder_names_the_target(tmp_path):
    target = tmp_path / "missing" / "out.txt"
    with pytest.raises(FileNotFoundError) as info:
        write_text(target, "x")
    assert info.value.filename == str(target)
    assert names(tmp_path) == []


@posix_only
def test_file_gets_normal_permissions(tmp_path, umask_022):
    target = tmp_path / "out.txt"
    write_text(target, "x")
    assert mode_of(target) == 0o644
    os.umask(0o027)
    write_bytes(target, b"y")
    assert mode_of(target) == 0o640


# ---------------------------------------------------------------------------
# replace_folder

def fill(folder, text, name="results.json"):
    (folder / name).write_text(text)
    (folder / "sub").mkdir()
    (folder / "sub" / "a.txt").write_text(text)


def ours(folder):
    return (folder / "results.json").exists()


def test_new_folder(tmp_path):
    target = tmp_path / "deep" / "report"
    with replace_folder(target) as folder:
        assert folder.parent == target.parent and folder.name.startswith(".report.")
        assert names(folder) == [] and not target.exists()
        fill(folder, "new")
    assert (target / "sub" / "a.txt").read_text() == "new"
    assert names(target.parent) == ["report"]


def test_replaces_replaceable_folder(tmp_path):
    target = tmp_path / "report"
    target.mkdir()
    fill(target, "old")
    with replace_folder(target, replaceable=ours) as folder:
        fill(folder, "new")
    assert (target / "results.json").read_text() == "new"
    assert names(target) == ["results.json", "sub"]
    assert names(tmp_path) == ["report"]


def test_default_replaces_only_an_empty_folder(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    with replace_folder(target) as folder:
        fill(folder, "new")
    assert (target / "results.json").read_text() == "new"
    with pytest.raises(FileExistsError, match="not written by crashctl"):
        with replace_folder(target):
            pytest.fail("the block must not run")
    assert (target / "results.json").read_text() == "new"
    assert names(tmp_path) == ["out"]


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt])
def test_failure_keeps_old_folder(tmp_path, error):
    target = tmp_path / "report"
    target.mkdir()
    fill(target, "old")
    with pytest.raises(error):
        with replace_folder(target, replaceable=ours) as folder:
            fill(folder, "new")
            raise error()
    assert (target / "results.json").read_text() == "old"
    assert (target / "sub" / "a.txt").read_text() == "old"
    assert names(tmp_path) == ["report"]


def test_failure_without_old_folder(tmp_path):
    with pytest.raises(Boom):
        with replace_folder(tmp_path / "report") as folder:
            fill(folder, "new")
            raise Boom()
    assert names(tmp_path) == []


def test_refuses_folder_that_is_not_replaceable(tmp_path):
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.md").write_text("keep me")
    with pytest.raises(FileExistsError) as info:
        with replace_folder(target, replaceable=ours):
            pytest.fail("the block must not run")
    message = str(info.value)
    assert str(target) in message and "not written by crashctl" in message
    assert "choose another folder" in message
    assert names(target) == ["notes.md"] and names(tmp_path) == ["mine"]


def test_refuses_a_file(tmp_path):
    target = tmp_path / "report"
    target.write_text("a file")
    with pytest.raises(FileExistsError, match="is a file"):
        with replace_folder(target, replaceable=lambda p: True):
            pytest.fail("the block must not run")
    assert target.read_text() == "a file" and names(tmp_path) == ["report"]


def test_rechecks_before_the_swap(tmp_path):
    target = tmp_path / "report"
    target.mkdir()
    fill(target, "old")
    with pytest.raises(FileExistsError, match="changed while") as info:
        with replace_folder(target,
                            replaceable=lambda p: not (p / "notes.md").exists()) as folder:
            fill(folder, "new")
            # the user saves a file into the old output while the new one is written
            (target / "notes.md").write_text("my notes")
    assert str(target) in str(info.value)
    assert (target / "notes.md").read_text() == "my notes"
    assert (target / "results.json").read_text() == "old"
    assert names(tmp_path) == ["report"]


def test_recheck_catches_a_file_in_place_of_an_absent_target(tmp_path):
    target = tmp_path / "report"
    with pytest.raises(FileExistsError, match="is a file"):
        with replace_folder(target) as folder:
            fill(folder, "new")
            target.write_text("created meanwhile")
    assert target.read_text() == "created meanwhile" and names(tmp_path) == ["report"]


def test_failed_second_rename_puts_the_old_folder_back(tmp_path, monkeypatch):
    target = tmp_path / "report"
    target.mkdir()
    fill(target, "old")
    real_rename = os.rename
    calls = []

    def rename(src, dst):
        calls.append((os.fspath(src), os.fspath(dst)))
        if len(calls) == 2:           # the new folder into place
            raise OSError("simulated failure")
        real_rename(src, dst)

    monkeypatch.setattr(atomic.os, "rename", rename)
    with pytest.raises(OSError, match="simulated"):
        with replace_folder(target, replaceable=ours) as folder:
            fill(folder, "new")
    monkeypatch.undo()
    assert len(calls) == 3 and calls[2] == (calls[0][1], str(target))
    assert (target / "results.json").read_text() == "old"
    assert names(tmp_path) == ["report"]


@posix_only
def test_folder_gets_normal_permissions(tmp_path, umask_022):
    target = tmp_path / "report"
    with replace_folder(target) as folder:
        (folder / "a.txt").write_text("x")
    assert mode_of(target) == 0o755


# ---------------------------------------------------------------------------
# savefig

@pytest.fixture
def figure():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1], [0, 1])
    return fig


@pytest.mark.parametrize("name, magic", [("f.png", b"\x89PNG"), ("f.pdf", b"%PDF"),
                                         ("f.svg", b"<?xm"), ("f", b"\x89PNG")])
def test_savefig_format_from_suffix(tmp_path, figure, name, magic):
    out = savefig(figure, tmp_path / name, dpi=40)
    assert out == tmp_path / name and out.read_bytes()[:4] == magic
    assert names(tmp_path) == [name]


def test_savefig_keeps_figure_open(tmp_path):
    import matplotlib.pyplot as plt

    fig = plt.figure()
    try:
        savefig(fig, tmp_path / "a.png", dpi=40)
        assert plt.fignum_exists(fig.number)
    finally:
        plt.close(fig)


def test_savefig_unknown_format_leaves_nothing(tmp_path, figure):
    old = write_bytes(tmp_path / "f.xyz", b"old")
    with pytest.raises(ValueError):
        savefig(figure, old)
    assert old.read_bytes() == b"old" and names(tmp_path) == ["f.xyz"]
