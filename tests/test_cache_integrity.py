"""The fast path's disk cache: a library is loaded only if it matches its manifest, from a folder the user owns.

A damaged library is never loaded (dlopen of a truncated one is a Bus error,
of one with flipped bytes a Segmentation fault): it is rebuilt with a note,
which the damage cases check in a fresh process, where a crash shows as the
exit code. They rebuild with a stand-in "compiler" that copies a library gcc
built once for this session (the rebuild path is the real one; only gcc's
second of work is skipped): its log also counts the builds.

Tests run as root here, and permission bits do not stop root: the folder
owned by another user is made with ``os.chown`` (or, not as root, by
pretending the process runs under another uid); the unreadable and
unwritable folders are checked through the CLI in a child process that, as
root, has given up the capabilities that override permission bits.
"""

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import sys

import pytest

from hipslip_casadi.backends.compiled import CompilationError, FastOptions, compiled_gait_functions, solve_gait_fast

NOBODY = 65534

_CHILD = """
import json, sys
from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions, solve_gait_fast
opts = FastOptions(cache_dir=sys.argv[1], compiler=sys.argv[2])
f = compiled_gait_functions(opts)
g = solve_gait_fast(options=opts)
print(json.dumps({"built": f.built, "library": str(f.library_path), "torque": g.torque, "solver": g.solver}))
"""


class FakeCompiler:
    """The stand-in compiler's path (``str()`` of it is the FastOptions.compiler) and its build log."""

    def __init__(self, path, log):
        self.path, self.log = path, log

    def __str__(self):
        return str(self.path)

    def builds(self):
        return len(self.log.read_text().splitlines()) if self.log.exists() else 0

    def reset(self):
        self.log.unlink(missing_ok=True)


@pytest.fixture(scope="module")
def reference(c_compiler):
    """The libraries gcc built (the session cache): 40 steps (the solve) and 80 (its check); the gait solved."""
    lib40 = compiled_gait_functions().library_path
    lib80 = compiled_gait_functions(FastOptions(steps=80)).library_path
    return (lib40, lib80), solve_gait_fast().torque


@pytest.fixture(scope="module")
def fakecc(tmp_path_factory, reference):
    """A stand-in C compiler: copies the reference library to its ``-o`` target and logs each build."""
    where = tmp_path_factory.mktemp("fakecc")
    log = where / "builds.log"
    script = where / "fakecc"
    script.write_text(
        "#!/bin/sh\n"
        'if [ "$1" = "--version" ]; then echo "fakecc 1"; exit 0; fi\n'
        f'echo build >> "{log}"\n'
        'while [ $# -gt 0 ]; do if [ "$1" = "-o" ]; then out="$2"; fi; shift; done\n'
        f'case "$out" in *_80_*) cp "{reference[0][1]}" "$out" ;; *) cp "{reference[0][0]}" "$out" ;; esac\n'
    )
    script.chmod(0o755)
    return FakeCompiler(script, log)


@pytest.fixture(scope="module")
def golden(tmp_path_factory, fakecc):
    """A cache folder holding a good library and its manifest, built through ``fakecc``."""
    folder = tmp_path_factory.mktemp("golden")
    for steps in (40, 80):  # the solve's library and its check's
        funcs = compiled_gait_functions(FastOptions(cache_dir=str(folder), compiler=str(fakecc),
                                                                steps=steps))
        assert funcs.built
    assert fakecc.builds() == 2
    return folder


@pytest.fixture
def cached(tmp_path, golden, fakecc):
    """A copy of ``golden`` in a new private folder (not yet loaded by this process); the build log emptied."""
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    for p in golden.iterdir():
        shutil.copy2(p, folder / p.name)
    fakecc.reset()
    (lib,) = folder.glob("*_40_*.so")  # the one damaged by the tests
    return folder, lib


def _manifest(library):
    return json.loads(library.with_suffix(".json").read_text())


def _run_child(folder, fakecc):
    return subprocess.run([sys.executable, "-c", _CHILD, str(folder), str(fakecc)], capture_output=True,
                          text=True, timeout=120)


def _truncate(lib):
    with open(lib, "r+b") as fh:
        fh.truncate(lib.stat().st_size // 2)


def _flip_bytes(lib):
    data = bytearray(lib.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    lib.write_bytes(bytes(data))  # in place, same size


def _edit_manifest(lib, **changes):
    man = lib.with_suffix(".json")
    man.write_text(json.dumps(dict(json.loads(man.read_text()), **changes)))


def _rewrite_manifest_to_match(lib):
    data = lib.read_bytes()
    _edit_manifest(lib, size=len(data), sha256=hashlib.sha256(data).hexdigest())


def _truncate_and_rewrite_manifest(lib):
    """Damage the manifest cannot show: the library truncated and its manifest rewritten to match it."""
    _truncate(lib)
    _rewrite_manifest_to_match(lib)


def _garbage_and_rewrite_manifest(lib):
    """A file that is no library at all, its manifest rewritten to match (dlopen fails, no crash)."""
    lib.write_bytes(b"not a shared library")
    _rewrite_manifest_to_match(lib)


DAMAGE = {
    "truncated library": (_truncate, "bytes but its manifest says"),
    "flipped bytes": (_flip_bytes, "does not match the sha256 in its manifest"),
    "garbage library": (lambda lib: lib.write_bytes(b"not a shared library"), "bytes but its manifest says"),
    "library writable by others": (lambda lib: lib.chmod(0o777), "is owned or writable by another user"),
    "missing manifest": (lambda lib: lib.with_suffix(".json").unlink(), "has no manifest"),
    "manifest not JSON": (lambda lib: lib.with_suffix(".json").write_bytes(b"\xff{"), "not valid JSON"),
    "manifest with another sha256": (lambda lib: _edit_manifest(lib, sha256="0" * 64),
                                     "does not match the sha256 in its manifest"),
    "manifest of other code": (lambda lib: _edit_manifest(lib, source_sha256="0" * 64),
                               "has a manifest written for other code"),
    "truncated library, manifest rewritten to match": (_truncate_and_rewrite_manifest,
                                                       "could not be loaded in a child process ("),
    "garbage library, manifest rewritten to match": (_garbage_and_rewrite_manifest,
                                                     "could not be loaded in a child process ("),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_cache_is_rebuilt_not_loaded(damage, cached, fakecc, reference):
    folder, lib = cached
    apply, reason = DAMAGE[damage]
    apply(lib)
    out = _run_child(folder, fakecc)
    assert out.returncode == 0, (out.returncode, out.stderr[-800:])  # not -7 (Bus error) or -11 (Segfault)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["built"] is True and info["library"] == str(lib)
    assert fakecc.builds() == 1  # rebuilt once
    assert info["solver"] == "compiled" and info["torque"] == reference[1]  # a verified gait, the same one
    note = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(note) == 1 and note[0].startswith(f"hipslip-casadi: the cached fast-path library {lib} ")
    assert reason in note[0] and note[0].endswith("; rebuilding it")
    # the rebuilt library matches its new manifest, is private again and is loaded as it is next time
    data = lib.read_bytes()
    man = _manifest(lib)
    assert man["size"] == len(data) and man["sha256"] == hashlib.sha256(data).hexdigest()
    assert lib.stat().st_mode & 0o022 == 0
    assert compiled_gait_functions(FastOptions(cache_dir=str(folder), compiler=str(fakecc))).built is False
    assert fakecc.builds() == 1
    assert sorted(p.suffix for p in folder.iterdir()) == [".c", ".c", ".json", ".json", ".so", ".so"]  # no temporary


def test_damage_found_in_process_is_logged_and_rebuilt(cached, fakecc, caplog):
    """The note goes through the package's logger (``hipslip_casadi.backends.compiled``), at WARNING."""
    folder, lib = cached
    _truncate(lib)
    with caplog.at_level("WARNING", logger="hipslip_casadi.backends.compiled.build"):
        funcs = compiled_gait_functions(FastOptions(cache_dir=str(folder), compiler=str(fakecc)))
    assert funcs.built and funcs.library_path == lib and fakecc.builds() == 1
    assert [r.levelname for r in caplog.records] == ["WARNING"]
    assert "truncated or damaged" in caplog.records[0].getMessage()


def test_concurrent_loads_of_a_damaged_cache_rebuild_once(cached, fakecc, reference):
    """Two fresh processes find the same damaged library: one rebuilds (folder lock), the other waits and loads."""
    folder, lib = cached
    _truncate(lib)
    procs = [subprocess.Popen([sys.executable, "-c", _CHILD, str(folder), str(fakecc)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-500:] for o in outs]
    infos = [json.loads(o[0].strip().splitlines()[-1]) for o in outs]
    assert sorted(i["built"] for i in infos) == [False, True]
    assert fakecc.builds() == 1
    assert {i["torque"] for i in infos} == {reference[1]}
    assert sum("rebuilding it" in o[1] for o in outs) == 1


def test_a_library_file_is_loaded_in_a_child_once_and_again_after_any_change(cached, fakecc, monkeypatch, caplog):
    """The child's load is recorded against the file's identity (its ctime among it), which a manifest
    rewritten to match a damaged library does not restore; a library built here needs no child."""
    from hipslip_casadi.backends.compiled import build
    from hipslip_casadi.gait.equations import equations_for

    folder, lib = cached
    children = []
    real = build._load_problem
    monkeypatch.setattr(build, "_load_problem", lambda library, names: children.append(library) or real(library, names))
    opts = FastOptions(cache_dir=str(folder), compiler=str(fakecc))

    def load():  # a fresh process's load, without the process's own cache of loaded libraries
        return build._compiled.__wrapped__(equations_for(None, None), opts.steps, build.cache_dir(opts),
                                           opts.compiler, opts.optimization)

    assert load().built is False and children == [lib]  # a copied file: loaded in a child first
    assert load().built is False and children == [lib]  # the same file: not again
    _truncate_and_rewrite_manifest(lib)  # the manifest still records the identity of the whole file
    with caplog.at_level("WARNING", logger="hipslip_casadi.backends.compiled.build"):
        assert load().built is True and fakecc.builds() == 1
    assert children == [lib, lib, lib]  # loaded in a child (it crashed there), again under the lock, rebuilt
    assert "could not be loaded in a child process (" in caplog.records[0].getMessage()
    assert load().built is False and children == [lib, lib, lib]  # built here: no child needed


@pytest.mark.parametrize("which", [".so", ".json", ".c"])
def test_a_folder_in_place_of_a_cached_file_is_reported_as_such(cached, fakecc, which):
    """Not removed (it may hold someone's files), not mistaken for a compiler failure: one line naming it."""
    folder, lib = cached
    target = lib.with_suffix(which)
    target.unlink()
    target.mkdir()
    (target / "keep").write_text("mine")
    with pytest.raises(CompilationError) as err:
        compiled_gait_functions(FastOptions(cache_dir=str(folder), compiler=str(fakecc)))
    msg = str(err.value)
    assert "\n" not in msg and "compiler" not in msg and "gcc" not in msg
    assert msg.startswith(f"the cached fast-path {'library' if which == '.so' else 'file'} {target} is a folder; "
                          "remove it (it is rebuilt), or set FastOptions.cache_dir")
    assert fakecc.builds() == 0 and (target / "keep").read_text() == "mine"


# ----------------------------------------------------------------------------------------------
# who may write the folder


@pytest.mark.parametrize("mode, who", [(0o770, "its group"), (0o757, "other users"),
                                       (0o777, "its group and other users")], ids=["770", "757", "777"])
def test_folder_writable_by_others_is_refused(cached, fakecc, mode, who):
    folder, lib = cached
    before = lib.read_bytes()
    folder.chmod(mode)
    opts = FastOptions(cache_dir=str(folder), compiler=str(fakecc))
    with pytest.raises(CompilationError) as err:
        compiled_gait_functions(opts)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"the fast-path cache folder {folder} is writable by {who} (mode {mode:04o})")
    assert f"run chmod go-w {folder}" in msg and "HIPSLIP_CACHE_DIR" in msg
    assert fakecc.builds() == 0 and lib.read_bytes() == before  # refused before anything was built or loaded
    folder.chmod(0o755)  # as the message says: then the same library loads
    assert compiled_gait_functions(opts).built is False


def test_folder_owned_by_another_user_is_refused(cached, fakecc, monkeypatch):
    folder, _ = cached
    if os.geteuid() == 0:
        os.chown(folder, NOBODY, NOBODY)
    else:  # pragma: no cover - only when the tests do not run as root
        uid = os.geteuid()
        monkeypatch.setattr(os, "geteuid", lambda: uid + 1)
    with pytest.raises(CompilationError, match=r"^the fast-path cache folder .* belongs to another user \(uid \d+\), "
                                               r"who could replace the compiled code loaded from it; set "
                                               r"FastOptions.cache_dir or \$HIPSLIP_CACHE_DIR"):
        compiled_gait_functions(FastOptions(cache_dir=str(folder), compiler=str(fakecc)))
    assert fakecc.builds() == 0


def test_new_cache_folder_is_private_whatever_the_umask(tmp_path, fakecc):
    fakecc.reset()
    old = os.umask(0o002)  # a common umask (user private groups): folders would be group-writable
    try:
        funcs = compiled_gait_functions(FastOptions(cache_dir=str(tmp_path / "a" / "b"),
                                                                compiler=str(fakecc)))
    finally:
        os.umask(old)
    assert funcs.built
    assert (tmp_path / "a" / "b").stat().st_mode & 0o777 == 0o700


def test_cache_path_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(CompilationError, match=r"^the fast-path cache folder .*/file is not a folder; set "):
        compiled_gait_functions(FastOptions(cache_dir=str(tmp_path / "file")))
    with pytest.raises(CompilationError, match=r"^cannot create the fast-path cache folder .*/file/sub \(Not a "
                                               r"directory\); set FastOptions.cache_dir"):
        compiled_gait_functions(FastOptions(cache_dir=str(tmp_path / "file" / "sub")))


# ----------------------------------------------------------------------------------------------
# folders the user cannot read or write


def _obey_permission_bits():
    """``preexec_fn``: as root, drop CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH, so the child obeys permission bits.

    Dropped from the capability bounding set (``prctl(PR_CAPBSET_DROP)``), the
    capabilities are gone from the program the child executes.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH (linux/capability.h)
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


@pytest.mark.parametrize("mode, message", [
    (0o000, "cannot read the fast-path cache folder {} (Permission denied); set FastOptions.cache_dir"),
    (0o500, "cannot write to the fast-path cache folder {} (Permission denied); set FastOptions.cache_dir"),
], ids=["unreadable", "read-only"])
def test_unusable_folder_is_one_line_and_exit_1(tmp_path, request, mode, message):
    if mode == 0o500:  # read-only: found when the compiler's output is written, after the compiler is found
        request.getfixturevalue("c_compiler")
    kwargs = {}
    if os.geteuid() == 0:
        try:  # can this process drop capabilities? (a container may not allow it)
            subprocess.run(["true"], preexec_fn=_obey_permission_bits, check=True)
        except (OSError, subprocess.SubprocessError) as err:  # pragma: no cover - depends on the container
            pytest.skip(f"root cannot be made to obey permission bits here ({err})")
        kwargs["preexec_fn"] = _obey_permission_bits
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    folder.chmod(mode)
    env = dict(os.environ, HIPSLIP_CACHE_DIR=str(folder))
    try:
        out = subprocess.run([sys.executable, "-m", "hipslip_casadi.cli", "solve", "--backend", "compiled"],
                             capture_output=True, text=True, env=env, timeout=120, **kwargs)
    finally:
        folder.chmod(0o700)
    assert out.returncode == 1, out.stderr[-800:]
    assert out.stdout == ""
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hipslip: error: " + message.format(folder)), out.stderr
    assert list(folder.iterdir()) == []
