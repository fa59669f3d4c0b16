"""Faults at the command line: interrupts, bad and odd inputs, unwritable or failing output, closed pipes.

The exit-code rule of every command (README, "Exit codes"): 0 complete, 1 no
verified result or target not reached, 2 invalid input (before any work),
130 / 143 interrupted by SIGINT / SIGTERM, 141 stdout closed by its reader.
Each code is produced here for solve, study, simulate, continue and optimize
with real inputs and real signals (sweep is tested in test_sweep.py).
Most tests run ``cli.main`` in this process (cheap); a few run the console
script, as a user does, where only a separate process shows the behaviour.
"""

import errno
import functools
import json
import math
import os
import pty
import re
import select
import signal
import subprocess
import sys
import threading
import time

import pytest

import hipslip_casadi.io as hio
from hipslip_casadi import ParameterError, Parameters, SolverOptions
from hipslip_casadi.cli import EXIT_BROKEN_PIPE, PROGRESS_PREFIX, main
from hipslip_casadi.commands.continue_ import MAX_POINTS
from hipslip_casadi.commands.simulate import MAX_STRIDES
from hipslip_casadi.interrupts import Interrupted, handle_signals
from hipslip_casadi.study import Case, solve_cases

HIPSLIP = os.path.join(os.path.dirname(sys.executable), "hipslip")
CMD = [HIPSLIP] if os.path.exists(HIPSLIP) else [sys.executable, "-m", "hipslip_casadi.cli"]
DEBRIS = re.compile(r"(\.tmp$|\.staging-|\.retired-|^\.probe\.)")


@pytest.fixture
def send_signal():
    """``send_signal(delay, signum)`` sends a real signal to this process from a timer thread.

    Signals that arrive outside ``cli.main`` (which handles them) are only recorded:
    a late SIGTERM must not kill the test run.
    """
    stray = []
    previous = {s: signal.signal(s, lambda n, f: stray.append(n)) for s in (signal.SIGINT, signal.SIGTERM)}
    timers = []
    sent = {}

    def send(delay, signum):
        def fire():
            sent["t"] = time.monotonic()
            os.kill(os.getpid(), signum)

        t = threading.Timer(delay, fire)
        t.start()
        timers.append(t)
        return sent

    yield send
    for t in timers:
        t.cancel()
        t.join()
    for s, h in previous.items():
        signal.signal(s, h)


def debris(folder):
    """Temporary, staging, retired or probe files left anywhere under ``folder``."""
    return sorted(os.path.join(root, n) for root, dirs, files in os.walk(folder) for n in dirs + files
                  if DEBRIS.search(n))


def one_line(err):
    """The one line on stderr of a failure, after any progress records (log lines, which a run slower than the
    progress interval prints whatever its outcome): the contract does not depend on the machine's speed."""
    lines = err.strip().splitlines()
    progress = 0
    while progress < len(lines) and lines[progress].startswith(PROGRESS_PREFIX):
        progress += 1
    assert len(lines) == progress + 1, err
    assert lines[-1].startswith("hipslip: ") and not lines[-1].startswith(PROGRESS_PREFIX) and "Traceback" not in err
    return lines[-1]


def test_a_failure_after_progress_records_is_still_one_line(capfd, monkeypatch):
    """A continuation slower than the progress interval (every solve, here) logs progress before its error line:
    the error is still one line, and the records say what they are."""
    from hipslip_casadi.gait import homotopy

    monkeypatch.setattr(homotopy, "PROGRESS_INTERVAL", 0.0)
    assert main(["solve", "--speed", "1.0"]) == 1
    err = capfd.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) > 1 and all(ln.startswith(PROGRESS_PREFIX + "continuation with ") for ln in lines[:-1])
    assert one_line(err).startswith("hipslip: no gait found: ")


# ------------------------------------------------------------------ the exit-code rule, command by command

OUT = ["--out", "out"]
#: command -> (argv complete: exit 0, argv without a verified result or short of its target: exit 1,
#:             argv invalid: exit 2, argv long enough to be interrupted after 0.4 s)
COMMANDS = {
    "solve": (["solve", "--mass", "70"], ["solve", "--speed", "1.0"], ["solve", "--mass", "-3"],
              ["solve", "--gravity", "1e-300", "--method", "kinsol"]),  # KINSOL crawls ~6 s (Newton stops at 3%)
    "study": (None, None, ["study", "teunissen2007", "--out", ""], ["study", "teunissen2007", *OUT]),
    "simulate": (["simulate", "--strides", "2", *OUT],
                 ["simulate", "--touchdown-vx", "3", "--touchdown-vy", "-3", "--regulator", "none", *OUT],
                 ["simulate", "--strides", "0", *OUT], ["simulate", "--strides", "2000", *OUT]),
    "continue": (["continue", "--parameter", "speed", "--to", "3.02", "--points", "20", *OUT],
                 ["continue", "--parameter", "speed", "--to", "3.5", "--points", "3", *OUT],
                 ["continue", "--parameter", "speed", "--to", "3", *OUT],
                 ["continue", "--parameter", "speed", "--to", "6", "--max-step", "0.002", "--points", "900", *OUT]),
    # (an optimum with a flight phase: the default problem's has none, and hipslip optimize warns of it on stderr)
    "optimize": (["optimize", "--intervals", "6", "--min-flight-time", "0.02"],
                 ["optimize", "--intervals", "6", "--torque-bound", "10"],
                 ["optimize", "--intervals", "401"], ["optimize", "--intervals", "200"]),
}


@pytest.mark.parametrize("command", ["solve", "simulate", "continue", "optimize"])
def test_exit_0_complete_and_1_without_result(capfd, tmp_path, command):
    ok, fail, _, _ = COMMANDS[command]
    assert main(ok) == 0, capfd.readouterr().err
    out, err = capfd.readouterr()
    assert err == "" and out
    if "--out" in ok:
        assert sorted(os.listdir(tmp_path / "out")) and not debris(tmp_path)
        for f in os.listdir(tmp_path / "out"):
            os.unlink(tmp_path / "out" / f)
        os.rmdir(tmp_path / "out")
    assert main(fail) == 1
    out, err = capfd.readouterr()
    line = one_line(err)
    if command == "continue":  # the verified part of the family is written; the line says the target was missed
        assert line.startswith("hipslip: incomplete: the target speed = 3.5 m/s was not reached")
        assert sorted(os.listdir(tmp_path / "out")) == ["bifurcation.pdf", "bifurcation.png", "continuation.csv",
                                                        "summary.json"]
        assert "summary.json" in out
    else:
        assert line.startswith("hipslip: no gait found: ") and out == ""
        assert not (tmp_path / "out").exists()
    assert not debris(tmp_path)


def test_study_exit_0_and_1(capfd, tmp_path, monkeypatch):
    """The study command's own part (the studies are tested in their files): files printed, failures one line."""
    import types

    from hipslip_casadi import GaitNotFoundError
    from hipslip_casadi.io import write_files

    def run(out, progress=None, command=None, figure_output=None):
        gaits = solve_cases([Case("a", Parameters(mass=70.0))])
        return write_files(out, {"t.csv": f"torque\n{gaits['a'].torque!r}\n"})

    def fail(out, progress=None, command=None, figure_output=None):
        raise GaitNotFoundError("case 'x': no gait")

    import hipslip_studies

    fake = {"ok": types.SimpleNamespace(run=run), "bad": types.SimpleNamespace(run=fail)}
    monkeypatch.setattr(hipslip_studies, "STUDIES", {name: name for name in fake})
    monkeypatch.setattr(hipslip_studies, "load", fake.__getitem__)
    assert main(["study", "ok", "--out", "res"]) == 0
    out, err = capfd.readouterr()
    assert err == "" and out.strip() == str(tmp_path / "res" / "t.csv")
    assert main(["study", "bad", "--out", "res2"]) == 1
    out, err = capfd.readouterr()
    assert one_line(err) == "hipslip: no gait found: case 'x': no gait" and out == ""
    assert not (tmp_path / "res2").exists() and not debris(tmp_path)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_exit_2_invalid_input_before_any_work(capfd, tmp_path, monkeypatch, command):
    _forbid_computing(monkeypatch)
    argv = COMMANDS[command][2]
    t0 = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t0 < 5.0
    out, err = capfd.readouterr()
    assert one_line(err).startswith(("hipslip: invalid input: ", "hipslip: error: ")) and out == ""
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_exit_130_143_interrupted_promptly_nothing_recorded(capfd, tmp_path, send_signal, command, signum):
    argv = COMMANDS[command][3]
    sent = send_signal(0.4, signum)
    t0 = time.monotonic()
    code = main(argv)
    done = time.monotonic()
    out, err = capfd.readouterr()
    assert "t" in sent and sent["t"] < done, f"the command ended ({code}) before the signal: make it longer"
    assert code == 128 + signum
    assert one_line(err) == (f"hipslip: interrupted by {signal.Signals(signum).name}; no result was recorded and "
                             "no partial output was left")
    assert out == ""
    assert done - sent["t"] < 5.0, f"stopped {done - sent['t']:.1f} s after the signal (started {t0})"
    assert os.listdir(tmp_path) == []  # no output folder, no debris


def test_solve_cases_never_records_an_interrupt(send_signal):
    """failures="record" records failed cases, but a signal stops the study: nothing after it is solved."""
    cases = [Case(("g", i), Parameters(gravity=g)) for i, g in enumerate((9.0, 1e-300, 8.0))]
    seen = []

    def progress(i, n, case, gait):
        seen.append((case.key, gait))
        if i == 1:
            send_signal(0.3, signal.SIGINT)  # during case 1 (a failing continuation of about 15 s)

    with handle_signals(), pytest.raises(Interrupted) as info:  # KINSOL: the failing continuation crawls
        solve_cases(cases, failures="record", progress=progress, options=SolverOptions(method="kinsol"))
    assert info.value.signum == signal.SIGINT
    assert [k for k, _ in seen] == [("g", 0)], f"case 1 ended before the signal or was recorded: {seen}"
    assert hasattr(seen[0][1], "torque")


def _long_casadi_call():
    """A CVODES integration of a few minutes (an oscillator over 1e6 periods at tight tolerances)."""
    import casadi as ca

    x = ca.MX.sym("x", 2)
    opts = {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 10**9}
    F = ca.integrator("long", "cvodes", {"x": x, "ode": ca.vertcat(x[1], -x[0])}, 0.0, 2e6 * math.pi, opts)
    return lambda: F(x0=[1.0, 0.0])


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_inside_a_casadi_call_is_raised_as_interrupted_and_stderr_given_back(send_signal, signum):
    from hipslip_casadi.quiet import captured_stderr

    call = _long_casadi_call()
    before_py, before_fd = sys.stderr, os.fstat(2)
    sent = send_signal(0.3, signum)
    with handle_signals(), pytest.raises(Interrupted) as info:
        try:
            with captured_stderr():
                call()
        except RuntimeError as err:  # what CasADi raises: it must not get here
            pytest.fail(f"the interrupt reached the caller as a solver failure: {err}")
    stopped = time.monotonic()
    assert info.value.signum == signum and stopped - sent["t"] < 2.0
    after_fd = os.fstat(2)
    assert sys.stderr is before_py and (after_fd.st_ino, after_fd.st_dev) == (before_fd.st_ino, before_fd.st_dev)


def test_a_deferred_signal_is_raised_by_the_next_check(send_signal):
    from hipslip_casadi.interrupts import check_interrupted, deferred

    with handle_signals():
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler has run by now: it recorded the signal, did not raise
                pass
        with pytest.raises(Interrupted) as info:
            check_interrupted()
        assert info.value.signum == signal.SIGTERM
        check_interrupted()  # raised once only


def test_a_capture_cut_short_is_given_back_before_the_last_line():
    """An interrupt can land where captured_stderr's restoring never runs (a generator dropped before its
    finally: what a signal at the wrong statement leaves); release_stderr, which the command line calls
    before its last line, gives stderr back, and does nothing a second time."""
    from hipslip_casadi.quiet import captured_stderr, release_stderr

    before_py, before_fd = sys.stderr, os.fstat(2)
    capture = captured_stderr()
    capture.__enter__()  # redirected, and never exited
    now = os.fstat(2)
    assert sys.stderr is not before_py and (now.st_ino, now.st_dev) != (before_fd.st_ino, before_fd.st_dev)
    release_stderr()
    after = os.fstat(2)
    assert sys.stderr is before_py and (after.st_ino, after.st_dev) == (before_fd.st_ino, before_fd.st_dev)
    release_stderr()
    capture.__exit__(None, None, None)  # the late finally finds nothing left to undo
    assert sys.stderr is before_py and os.fstat(2).st_ino == before_fd.st_ino


def test_a_signal_inside_a_finaliser_is_raised_by_the_next_check_and_not_printed():
    """A handler that runs inside __del__ raises where Python cannot pass the exception on ("Exception
    ignored in ..."); under handle_signals that printout is left out and the next check raises it."""
    from hipslip_casadi.interrupts import check_interrupted

    seen = []
    previous = sys.unraisablehook
    sys.unraisablehook = seen.append

    class SignalsWhenCollected:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler runs here, inside the finaliser
                pass

    try:
        with handle_signals():
            SignalsWhenCollected()  # collected at once
            with pytest.raises(Interrupted) as info:
                check_interrupted()
            assert info.value.signum == signal.SIGTERM
        assert seen == []
        class FailsWhenCollected:
            def __del__(self):
                raise ValueError("another error in a finaliser")

        with handle_signals():
            FailsWhenCollected()
        assert [type(u.exc_value) for u in seen] == [ValueError]  # any other one still reaches the hook
    finally:
        sys.unraisablehook = previous


# ------------------------------------------------------------------ real signals to the console script


def _start_study(out, *extra, **kw):
    """Run ``hipslip study damping-stability`` (40 stability scans, half a minute: long enough to be interrupted
    between its progress lines; the main job takes about as long as one of them) with stderr on a terminal
    (progress shown as a redrawn bar); return (proc, fd)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(CMD + ["study", "damping-stability", "--out", str(out), *extra], stdout=subprocess.PIPE,
                            stderr=slave, stdin=subprocess.DEVNULL, **kw)
    os.close(slave)
    return proc, master


def _read_pty(fd, until=None, timeout=60.0):
    text, end = b"", time.monotonic() + timeout
    while time.monotonic() < end:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            text += chunk
            if until is not None and until in text:
                break
    return text.decode("utf-8", "replace")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_study_killed_by_a_signal_leaves_nothing(tmp_path, signum):
    """A study stopped by SIGINT (folder absent) or SIGTERM (folder with an old set): one line, no debris."""
    out = tmp_path / "res"
    if signum == signal.SIGTERM:
        out.mkdir()
        (out / "damping_stability.csv").write_text("old\n")
    proc, fd = _start_study(out, *(["--force"] if signum == signal.SIGTERM else []), cwd=tmp_path)
    try:
        shown = _read_pty(fd, until=b"] 2/40 ", timeout=120)  # computing: two cases scanned (the bar's count)
        assert "] 2/40 " in shown, shown
        proc.send_signal(signum)
        t0 = time.monotonic()
        rest = _read_pty(fd)
        proc.wait(timeout=30)
        latency = time.monotonic() - t0
    finally:
        os.close(fd)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum
    assert proc.stdout.read() == b""
    proc.stdout.close()
    lines = [ln for ln in rest.replace("\r", "\n").splitlines() if ln.strip() and not ln.startswith("[")]
    assert lines == [f"hipslip: interrupted by {signal.Signals(signum).name}; no result was recorded and no "
                     "partial output was left"], rest
    assert latency < 10.0
    if signum == signal.SIGTERM:
        assert sorted(os.listdir(out)) == ["damping_stability.csv"] and \
            (out / "damping_stability.csv").read_text() == "old\n"
    else:
        assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == ([] if signum == signal.SIGINT else ["res"])
    assert not debris(tmp_path)


def test_closed_stdout_is_a_quiet_exit_141(tmp_path):
    """``hipslip solve --json | head -c 0``: no BrokenPipeError traceback, exit 128 + SIGPIPE."""
    proc = subprocess.Popen(CMD + ["solve", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            cwd=tmp_path)
    proc.stdout.close()  # the reader is gone before anything is written
    err = proc.stderr.read().decode()
    proc.stderr.close()
    proc.wait(timeout=120)
    assert proc.returncode == EXIT_BROKEN_PIPE == 141
    assert err == ""


def test_broken_pipe_in_process(capfd, monkeypatch):
    class Closed:
        def write(self, text):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["solve", "--json"]) == EXIT_BROKEN_PIPE
    monkeypatch.undo()
    assert capfd.readouterr().err == ""


def test_undecodable_argument_of_a_real_command_line(tmp_path):
    proc = subprocess.run(CMD + ["solve", "--mass", b"6\xff3"], capture_output=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and proc.stdout == b""
    assert proc.stderr == b"hipslip: error: argument 3 is not valid UTF-8 text: '6\\udcff3'\n"


# ------------------------------------------------------------------ output folders


@functools.lru_cache(maxsize=None)
def _import_the_package():
    """Import every module of hipslip_casadi (but its ``__main__``), once a process: a module first imported while
    :func:`_forbid_computing` patches ``solve_gait`` (a command's, loaded by the command line when first run)
    would bind the patch for good, and every later test of the process that solves would fail with its message."""
    import importlib
    import pkgutil

    import hipslip_casadi

    for info in pkgutil.walk_packages(hipslip_casadi.__path__, "hipslip_casadi."):
        if not info.name.endswith(".__main__"):
            importlib.import_module(info.name)


def _forbid_computing(monkeypatch):
    """Any solve fails the test: what is checked here must be checked before computing."""
    from hipslip_casadi import backends, study
    from hipslip_casadi.backends import cvodes
    from hipslip_casadi.commands import simulate

    _import_the_package()

    def computing(*args, **kwargs):
        raise AssertionError("computed before the input was checked")

    for mod in (backends, cvodes, study, simulate):
        monkeypatch.setattr(mod, "solve_gait", computing)


OUT_COMMANDS = {
    "study": ["study", "teunissen2007"],
    "simulate": ["simulate", "--strides", "3"],
    "continue": ["continue", "--parameter", "speed", "--to", "3.1"],
}


@pytest.mark.parametrize("where, reason", [
    ("", "output folder must not be empty"),
    ("afile/out", r"output folder 'afile/out' cannot be written \(Not a directory\)"),
    ("afile", "output folder 'afile' exists and is not a directory"),
    (".", "is the current folder or holds it"),
    ("ro/out", r"output folder 'ro/out' cannot be written \(Permission denied\)"),
])
@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_unwritable_out_is_exit_2_before_any_work(capfd, tmp_path, monkeypatch, command, where, reason):
    if where.startswith("ro") and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    (tmp_path / "afile").write_text("keep\n")
    (tmp_path / "ro").mkdir(mode=0o555)
    _forbid_computing(monkeypatch)
    t0 = time.perf_counter()
    assert main(OUT_COMMANDS[command] + ["--out", where]) == 2
    assert time.perf_counter() - t0 < 5.0  # a parse and a probe, not a computation
    out, err = capfd.readouterr()
    assert re.search(reason, one_line(err)) and out == ""
    assert sorted(os.listdir(tmp_path)) == ["afile", "ro"] and os.listdir(tmp_path / "ro") == []
    assert (tmp_path / "afile").read_text() == "keep\n"


@pytest.mark.parametrize("fault", ["full disk", "interrupt"])
def test_a_fault_while_writing_leaves_the_old_set_and_no_debris(capfd, tmp_path, monkeypatch, send_signal, fault):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "strides.csv").write_text("old\n")
    real = hio._write_synced
    written = []

    def failing(path, data):
        if written:  # the second file of the set
            if fault == "full disk":
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C, half-way through the set
        written.append(path)
        real(path, data)

    monkeypatch.setattr(hio, "_write_synced", failing)
    code = main(["simulate", "--strides", "2", "--out", str(out), "--force"])
    stdout, err = capfd.readouterr()
    line = one_line(err)
    if fault == "full disk":
        assert code == 1 and line == f"hipslip: error: No space left on device: {out}"
    else:
        assert code == 130 and line.startswith("hipslip: interrupted by SIGINT")
    assert len(written) == 1 and stdout == ""
    assert sorted(os.listdir(out)) == ["strides.csv"] and (out / "strides.csv").read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["sim"] and not debris(tmp_path)


# ------------------------------------------------------------------ the Python API takes numbers, not text


@pytest.mark.parametrize("value", [b"63", "63", bytearray(b"63"), 63 + 0j, True, None, [63.0]])
def test_parameters_refuse_text_and_other_non_numbers(value):
    with pytest.raises(ParameterError, match=r"mass must be a real number in \(0, 100000\) kg, got "):
        Parameters(mass=value)


def test_parameters_accept_numbers_and_normalise_minus_zero():
    import fractions

    import numpy as np

    for v in (63, 63.0, np.float64(63.0), np.int32(63), fractions.Fraction(63)):
        assert Parameters(mass=v).mass == 63.0 and type(Parameters(mass=v).mass) is float
    assert str(Parameters(damping=-0.0).damping) == "0.0"
    with pytest.raises(ParameterError, match=r"mass must be in \(0, 100000\) kg, got an integer too long to print"):
        Parameters(mass=10**5000)


# ------------------------------------------------------------------ fuzz: bad and odd command-line inputs

GAIT_OPTIONS = ["--mass", "--gravity", "--stiffness", "--relative-stiffness", "--damping", "--landing-angle-deg",
                "--leg-length", "--speed"]
NOT_NUMBERS = ["nan", "inf", "1e400", "", "abc", "6\udcff3", "9" * 400]
OUT_OF_RANGE = {
    "--mass": ["0", "-0", "-1", "1e-400", "100000"], "--gravity": ["0", "-9.81", "1000"],
    "--stiffness": ["0", "1e9"], "--relative-stiffness": ["0", "-2", "1e6"], "--damping": ["-1", "-1e-300", "1e9"],
    "--landing-angle-deg": ["0", "90", "-5", "95"], "--leg-length": ["0", "100"], "--speed": ["0", "-0", "100", "-3"],
}
COUNTS = ["0", "-1", "2.5", "1e400", "nan", "", "ten", "9" * 30, "-0"]


def _fuzz_cases():
    cases = []  # (argv, allowed exit codes)
    for opt in GAIT_OPTIONS:
        cases += [(["solve", opt, v], {2}) for v in NOT_NUMBERS + OUT_OF_RANGE[opt]]
    for cmd in (["simulate", "--out", "o"], ["continue", "--parameter", "speed", "--to", "4", "--out", "o"],
                ["optimize"]):
        cases += [(cmd + [opt, v], {2}) for opt, v in (("--mass", "nan"), ("--speed", "inf"), ("--gravity", ""),
                                                       ("--damping", "-1"), ("--landing-angle-deg", "90"))]
    cases += [(["solve", "--damping-model", v], {2}) for v in ("quad", "", "BILINEAR", "\udcff")]
    cases += [(["solve", "--backend", v], {2}) for v in ("gpu", "", "CVODES")]
    cases += [(argv, {2}) for argv in (
        [], ["nope"], [""], ["solve", "--mass"], ["solve", "--bogus"], ["solve", "extra"], ["--mass", "70"],
        ["solve", "--stiffness", "1", "--relative-stiffness", "2"], ["solve", "--mass", "70", "--mass", "abc"],
        ["solve", "--json=1"], ["solve", "--mass=-1"], ["solve", "--mass", "-inf"], ["solve", "--speed", "--json"],
        ["\udcff"], ["solve", "--\udcff"],
    )]
    # simulate
    sim = ["simulate", "--out", "o"]
    cases += [(sim + ["--strides", v], {2}) for v in COUNTS + [str(MAX_STRIDES + 1), "1e5"]]
    cases += [(sim + a, {2}) for a in (
        ["--regulator", "pid"], ["--regulator", ""], ["--gain", "5"], ["--regulator", "proportional", "--gain", "x"],
        ["--regulator", "proportional", "--gain", "-1"], ["--regulator", "proportional", "--gain", "nan"],
        ["--regulator", "proportional", "--gain", "1e6"], ["--perturb", "0.6"], ["--perturb", "-0.6"],
        ["--perturb", "nan"], ["--perturb", ""], ["--torque", "-1"], ["--torque", "0"], ["--torque", "nan"],
        ["--torque", "1e5"], ["--touchdown-vx", "3"], ["--touchdown-vy", "-1"],
        ["--touchdown-vx", "3", "--touchdown-vy", "1"], ["--touchdown-vx", "nan", "--touchdown-vy", "-1"],
        ["--touchdown-vx", "3", "--touchdown-vy", "-0"], ["--touchdown-vx", "1e400", "--touchdown-vy", "-1"],
        ["--out", ""], ["--out", "."], ["--out", "afile"], ["--out", "afile/x"], ["--strides"],
    )]
    # continue
    cont = ["continue", "--out", "o"]
    cases += [(cont + ["--parameter", v, "--to", "2"], {2}) for v in ("", "sped", "landing-angle", "foo", "\udcff")]
    cases += [(cont + a, {2}) for a in (["--to", "2"], ["--parameter", "speed"], ["--parameter", "speed", "--to"])]
    cases += [(cont + ["--parameter", "speed", "--to", v], {2}) for v in ("nan", "inf", "", "3", "-1", "1e400", "0",
                                                                         "100", "-0")]
    cases += [(cont + ["--parameter", "landing-angle-deg", "--to", v], {2}) for v in ("95", "90", "0")]
    cases += [(cont + ["--parameter", "mass", "--to", "70", "--points", v], {2})
              for v in COUNTS + ["1", str(MAX_POINTS + 1)]]
    cases += [(cont + ["--parameter", "mass", "--to", "70"] + a, {2}) for a in (
        ["--step", "0"], ["--step", "1"], ["--step", "nan"], ["--step", "-0.1"], ["--step", ""],
        ["--max-step", "1e-9"], ["--max-step", "2"], ["--max-step", "nan"], ["--step", "0.05", "--max-step", "0.02"],
        ["--step", "0.03"], ["--out", ""], ["--out", "afile"], ["--out", "."],
    )]
    # optimize
    cases += [(["optimize", "--intervals", v], {2}) for v in COUNTS + ["1", "401", "9" * 50]]
    cases += [(["optimize"] + a, {2}) for a in (
        ["--profile", "foo"], ["--profile", ""], ["--objective", "speed"], ["--objective", ""],
        ["--torque-bound", "0"], ["--torque-bound", "-1"], ["--torque-bound", "nan"], ["--torque-bound", "1e5"],
        ["--torque-bound", ""], ["--min-flight-time", "-1"], ["--min-flight-time", "10"],
        ["--min-flight-time", "nan"], ["--min-flight-time", ""], ["--json", "x"],
    )]
    # study
    cases += [(argv, {2}) for argv in (
        ["study"], ["study", "nope"], ["study", ""], ["study", "../teunissen2007"], ["study", "\udcff"],
        ["study", "teunissen2007", "--out", ""], ["study", "teunissen2007", "--out", "."],
        ["study", "teunissen2007", "--out", "afile"], ["study", "teunissen2007", "--out", "afile/x"],
        ["study", "teunissen2007", "--out"],
    )]
    # odd but valid: a verified result or one line saying why there is none, within the time guard
    cases += [(argv, {0, 1}) for argv in (
        ["solve", "--mass", " 70 "], ["solve", "--speed", "1e-300"], ["solve", "--damping", "-0"],
        ["solve", "--mass", "1_000"], ["solve", "--leg-length", "1e-300"], ["solve", "--landing-angle-deg", "89.9999"],
        ["simulate", "--strides", "1", "--out", "o"], ["simulate", "--strides", "1.0", "--out", "o"],
    )]
    return cases


FUZZ = _fuzz_cases()


def test_the_fuzz_list_is_large_and_covers_every_command():
    assert len(FUZZ) >= 169
    assert {argv[0] for argv, _ in FUZZ if argv} >= {"solve", "study", "simulate", "continue", "optimize"}


@pytest.mark.parametrize("argv, allowed", FUZZ, ids=[repr(a)[:80] for a, _ in FUZZ])
def test_fuzz_one_line_and_exit_code_never_a_traceback_or_a_hang(capfd, tmp_path, send_signal, argv, allowed):
    (tmp_path / "afile").write_text("keep\n")
    # a hang guard, not a speed test: an input error is refused before any work (checked below: nothing
    # written), but on a loaded machine even that can take more than a few seconds (it failed once at 10 s)
    budget = 60.0
    sent = send_signal(budget, signal.SIGINT)  # the guard: a hang is stopped by the CLI's own interrupt handling
    code = main(list(argv))
    out, err = capfd.readouterr()
    assert "t" not in sent, f"{argv} took more than {budget:g} s"
    assert code in allowed, err
    if code == 0:
        assert "Traceback" not in err
    else:
        one_line(err)
    if code == 2:  # refused before writing anything; with --json the refusal as one object of schema "error"
        assert sorted(os.listdir(tmp_path)) == ["afile"]
        if "--json" in argv:
            d = json.loads(out)
            assert d["kind"] == "error" and d["exit_code"] == 2 and d["message"] == err.strip()
        else:
            assert out == ""
    assert (tmp_path / "afile").read_text() == "keep\n" and not debris(tmp_path)
