"""Result sets are checked writable before any work and swapped into place whole (hipslip_casadi.io)."""

import os

import pytest

from hipslip_casadi import ParameterError
from hipslip_casadi.io import check_output_dir, write_files


def test_new_folder_receives_the_whole_set_and_no_debris(tmp_path):
    out = tmp_path / "a" / "b"
    check_output_dir(out)
    assert not (tmp_path / "a").exists()  # the probe leaves nothing behind
    written = write_files(out, {"x.csv": "1\n", "y.bin": b"\0\1"})
    assert [p.name for p in written] == ["x.csv", "y.bin"]
    assert (out / "x.csv").read_text() == "1\n" and (out / "y.bin").read_bytes() == b"\0\1"
    assert sorted(os.listdir(tmp_path / "a")) == ["b"]


def test_existing_set_is_replaced_and_foreign_files_and_journal_kept(tmp_path):
    out = tmp_path / "r"
    write_files(out, {"x.csv": "old\n", "old_only.md": "keep me\n"})
    (out / ".partial").mkdir()
    (out / ".partial" / "journal.bin").write_text("{}\n")
    write_files(out, {"x.csv": "new\n"})
    assert (out / "x.csv").read_text() == "new\n"
    assert (out / "old_only.md").read_text() == "keep me\n"
    assert (out / ".partial" / "journal.bin").read_text() == "{}\n"
    assert sorted(os.listdir(tmp_path)) == ["r"]


def test_a_failure_while_writing_leaves_the_old_set_untouched(tmp_path):
    out = tmp_path / "r"
    write_files(out, {"x.csv": "old\n"})

    class Boom:  # not bytes: writing it fails half-way through the set
        pass

    with pytest.raises(TypeError):
        write_files(out, {"a.csv": "new\n", "b.csv": Boom()})
    assert sorted(os.listdir(out)) == ["x.csv"] and (out / "x.csv").read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["r"]


def test_a_kill_between_the_renames_is_recovered(tmp_path):
    out = tmp_path / "r"
    write_files(out, {"x.csv": "old\n"})
    # what a kill between the two renames leaves: the old set retired (by a dead process) and a staging folder
    dead = 2**22 + 12345  # above the default pid_max: no such process
    os.replace(out, tmp_path / f".r.retired-{dead}-abcd")
    (tmp_path / f".r.staging-{dead}-abcd").mkdir()
    check_output_dir(out)
    assert sorted(os.listdir(tmp_path)) == ["r"] and (out / "x.csv").read_text() == "old\n"


def test_a_symlinked_folder_receives_the_set_in_its_target_and_no_debris(tmp_path):
    """A symlinked output folder (``--out link --force``) writes into the folder it points to: the link stays a
    link, the set lands in its target (files there that the set does not replace kept), nothing is left beside."""
    target = tmp_path / "store" / "target"
    write_files(target, {"x.csv": "old\n", "old_only.md": "keep me\n"})
    (tmp_path / "link").symlink_to(target, target_is_directory=True)
    written = write_files(tmp_path / "link", {"x.csv": "new\n"})
    assert (tmp_path / "link").is_symlink() and os.readlink(tmp_path / "link") == str(target)
    assert (target / "x.csv").read_text() == "new\n" and (target / "old_only.md").read_text() == "keep me\n"
    assert written == [tmp_path / "link" / "x.csv"]
    assert sorted(os.listdir(tmp_path)) == ["link", "store"] and sorted(os.listdir(tmp_path / "store")) == ["target"]


def test_a_retired_link_left_by_a_dead_write_is_removed(tmp_path):
    """What older versions left beside a symlinked folder they replaced: a ``.NAME.retired-PID-...`` link."""
    (tmp_path / "target").mkdir()
    write_files(tmp_path / "r", {"x.csv": "1\n"})
    dead = 2**22 + 12345  # above the default pid_max: no such process
    (tmp_path / f".r.retired-{dead}-abcd").symlink_to(tmp_path / "target")
    check_output_dir(tmp_path / "r")
    assert sorted(os.listdir(tmp_path)) == ["r", "target"]


def test_a_dangling_symlink_is_refused_naming_it(tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "nowhere" / "target")
    with pytest.raises(ParameterError, match="symbolic link to .*nowhere.* which does not exist"):
        check_output_dir(tmp_path / "link")
    assert sorted(os.listdir(tmp_path)) == ["link"]


def test_a_symlink_to_the_current_folder_is_refused(tmp_path, monkeypatch):
    (tmp_path / "work").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "work")
    monkeypatch.chdir(tmp_path / "work")
    with pytest.raises(ParameterError, match="current folder"):
        check_output_dir(tmp_path / "link")


@pytest.mark.parametrize("bad, reason", [
    ("", "must not be empty"),
    ("file", "is not a directory"),
    ("file/sub", "cannot be written"),
    ("nested", "holds sub-folders"),
    ("readonly/out", "cannot be written"),
])
def test_unwritable_or_unsuitable_folders_are_refused_before_any_work(tmp_path, monkeypatch, bad, reason):
    (tmp_path / "file").write_text("x")
    (tmp_path / "nested" / "child").mkdir(parents=True)
    (tmp_path / "readonly").mkdir(mode=0o555)
    if bad == "readonly/out" and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match=reason):
        check_output_dir(bad)


def test_the_current_folder_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match="current folder"):
        check_output_dir(".")


def test_git_commit_is_dirty_for_code_not_for_regenerated_results(tmp_path):
    """The provenance's commit says -dirty when tracked code changed, not when results/ were regenerated."""
    import shutil
    import subprocess

    from hipslip_casadi.study import git_commit

    if shutil.which("git") is None:
        pytest.skip("git is not installed")

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True,
                       env={**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
                            "GIT_COMMITTER_EMAIL": "t@t"})

    (tmp_path / "results").mkdir()
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "results" / "table.csv").write_text("a\n1\n")
    git("init", "-q")
    git("add", ".")
    git("commit", "-qm", "start")
    head = git_commit(tmp_path)
    assert head is not None and len(head) == 40
    (tmp_path / "results" / "table.csv").write_text("a\n2\n")
    git_commit.cache_clear()
    assert git_commit(tmp_path) == head
    (tmp_path / "code.py").write_text("x = 2\n")
    git_commit.cache_clear()
    assert git_commit(tmp_path) == head + "-dirty"
    git_commit.cache_clear()


def test_csv_writes_numpy_scalars_as_their_numbers():
    """A NumPy scalar in a row is written as the Python number (repr of np.float64 is 'np.float64(1.5)')."""
    import numpy as np

    from hipslip_casadi.io import csv_text

    row = {"a": np.float64(1.5), "b": np.bool_(True), "c": np.int64(3), "d": np.float64("nan"), "e": 0.1}
    assert csv_text([row], "abcde") == "a,b,c,d,e\n1.5,True,3,,0.1\n"
