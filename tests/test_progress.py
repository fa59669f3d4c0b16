"""Progress on a terminal and off it (issue 20, item 5): a bar redrawn in place on a TTY, a logged line every
PROGRESS_INTERVAL seconds when piped. Fake streams only: nothing here waits for the interval."""

import io
from types import SimpleNamespace

import pytest

from hipslip_casadi.commands import arguments
from hipslip_casadi.commands.arguments import progress_bar_text, progress_printer, progress_reporter


class Tty(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def _case(*key):
    return SimpleNamespace(key=key)


@pytest.mark.parametrize("done, total, bar", [(0, 4, "[....]"), (1, 4, "[#...]"), (3, 4, "[###.]"), (4, 4, "[####]"),
                                              (5, 4, "[####]"), (0, 0, "[####]")])
def test_the_bar_is_filled_by_the_finished_fraction(done, total, bar):
    assert progress_bar_text(done, total, 4) == bar


def test_a_study_draws_a_bar_redrawn_in_place_on_a_terminal(caplog, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    tty = Tty()
    with caplog.at_level("INFO", logger="hipslip_casadi"):
        progress = progress_printer(tty)
        progress(1, 4, _case("k = 10", "110/100"), SimpleNamespace(torque=12.5))
        assert arguments.PROGRESS.line_open  # an open line: the next message starts a new one
        progress(4, 4, _case("k = 15", "130/100"), object())
    assert caplog.messages == []  # on a terminal nothing is logged: the bar is the progress
    assert not arguments.PROGRESS.line_open
    lines = tty.getvalue().split("\r")[1:]  # each draw starts at the line's beginning
    assert len(lines) == 2 and tty.getvalue().count("\n") == 1 and lines[1].endswith("\n")
    assert lines[0].startswith("[#####...............] 1/4 k = 10 110/100 torque    12.50 N m, 0 s, about 0 s left")
    assert lines[1].startswith("[####################] 4/4 k = 15 130/100 no gait (recorded), 0 s")
    assert "left" not in lines[1]


def test_a_redrawn_line_covers_a_longer_one_and_never_wraps(caplog, monkeypatch):
    monkeypatch.setenv("COLUMNS", "41")
    tty = Tty()
    with caplog.at_level("INFO", logger="hipslip_casadi"):
        report = progress_reporter(tty, redraw=0.0)
        report("x" * 60, False)  # cut to the terminal's width less one: a wrapped line could not be redrawn
        report("short", False)  # padded over what the longer line left
        report("done", True)
    first, second, last = tty.getvalue().split("\r")[1:]
    assert first == "x" * 40 and second == "short".ljust(40) and last == "done \n"  # over "short", then ends


def test_off_a_terminal_a_study_logs_lines_not_a_bar(caplog):
    plain = io.StringIO()
    with caplog.at_level("INFO", logger="hipslip_casadi"):
        progress = progress_printer(plain)
        progress(4, 4, _case("k = 10"), SimpleNamespace(torque=1.0))  # the interval has not passed: nothing
        report = progress_reporter(plain, interval=0.0)
        report("[  4/4] k = 10", True)
    assert plain.getvalue() == "" and caplog.messages == ["[  4/4] k = 10"]
    with caplog.at_level("WARNING", logger="hipslip_casadi"):
        assert progress_printer(plain) is None  # --quiet
