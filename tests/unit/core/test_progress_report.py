"""ProgressReport off a terminal: plain lines at 10 % steps or after min_interval_s, a final line."""

import io

import pytest

from svmpc.progress_report import ProgressReport, named_progress


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_a_line_per_tenth_then_the_final_line():
    clock, out = FakeClock(), io.StringIO()
    with ProgressReport("rollouts", 600, stream=out, clock=clock) as bar:
        for _ in range(600):
            clock.now += 0.01  # 6 s in all: never the interval
            bar.advance()
    lines = _lines(out)
    assert len(lines) == 10  # 10 % ... 90 %, then "done" (100 % is the final line)
    assert lines[0] == "rollouts: 60/600 (10%), 1 s elapsed, about 5 s left"
    assert lines[1].startswith("rollouts: 120/600 (20%), ")
    assert [line.split("(")[1].split(")")[0] for line in lines[:9]] == [f"{10 * k}%" for k in range(1, 10)]
    assert lines[-1] == "rollouts: 600/600 done in 6 s"


def test_eta_and_elapsed_figures():
    clock, out = FakeClock(), io.StringIO()
    with ProgressReport("rollouts", 600, stream=out, clock=clock) as bar:
        clock.now += 95.0
        bar.advance(120)
    assert _lines(out)[0] == "rollouts: 120/600 (20%), 95 s elapsed, about 380 s left"


def test_at_most_one_line_per_advance_even_across_several_tenths():
    clock, out = FakeClock(), io.StringIO()
    with ProgressReport("batch", 100, stream=out, clock=clock, min_interval_s=1.0) as bar:
        clock.now += 50.0
        bar.advance(45)  # four tenths and the interval at once: one line
        assert len(_lines(out)) == 1
        bar.advance(1)  # 46 %: no new tenth, no time passed
        assert len(_lines(out)) == 1
        bar.advance(4)  # 50 %
        assert len(_lines(out)) == 2
    assert _lines(out)[0].startswith("batch: 45/100 (45%)")


def test_the_interval_gives_lines_between_tenths():
    clock, out = FakeClock(), io.StringIO()
    with ProgressReport("slow", 1000, stream=out, clock=clock, min_interval_s=15.0) as bar:
        for _ in range(50):  # 5 %: no tenth reached
            clock.now += 1.0
            bar.advance()
    lines = _lines(out)
    assert [line.split(",")[0] for line in lines[:-1]] == ["slow: 15/1000 (1%)", "slow: 30/1000 (3%)",
                                                         "slow: 45/1000 (4%)"]
    assert lines[-1] == "slow: 50/1000 done in 50 s"


def test_log_callback_note_and_zero_total():
    clock, got = FakeClock(), []
    with ProgressReport("HJ value", 10, log=got.append, clock=clock) as bar:
        clock.now += 2.0
        bar.advance(note="residual 1.0e-02")
        bar.advance(note="residual 9.0e-04")
    assert got == ["HJ value: 1/10 (10%), 2 s elapsed, about 18 s left, residual 1.0e-02",
                   "HJ value: 2/10 (20%), 2 s elapsed, about 8 s left, residual 9.0e-04",
                   "HJ value: 2/10 done in 2 s, residual 9.0e-04"]
    out = io.StringIO()
    with ProgressReport("nothing", 0, stream=out, clock=clock) as bar:
        bar.advance(0)
    assert _lines(out) == ["nothing: 0/0 done in 0 s"]


def test_disabled_prints_nothing():
    clock, out, got = FakeClock(), io.StringIO(), []
    with ProgressReport("quiet", 10, enabled=False, stream=out, clock=clock) as bar:
        for _ in range(10):
            clock.now += 100.0
            bar.advance()
    with ProgressReport("quiet", 10, enabled=False, log=got.append) as bar:
        bar.advance(10)
    assert out.getvalue() == "" and got == []
    with named_progress(enabled=False, stream=out) as report:
        report("labels", 5, 10)
    assert out.getvalue() == ""


def test_an_exception_gives_a_stopped_line():
    clock, out = FakeClock(), io.StringIO()
    with pytest.raises(RuntimeError):
        with ProgressReport("rollouts", 10, stream=out, clock=clock) as bar:
            bar.advance(3)
            raise RuntimeError("boom")
    assert _lines(out)[-1] == "rollouts: stopped at 3/10 after 0 s"


def test_named_progress_restarts_a_batch_when_done_goes_back():
    clock, out = FakeClock(), io.StringIO()
    with named_progress(stream=out, clock=clock) as report:
        for _ in range(2):  # two rollout passes over the same 10 steps
            for step in range(10):
                report("rollouts", step + 1, 10)
        report("labels", 3, 6)
    lines = _lines(out)
    assert lines.count("rollouts: 10/10 done in 0 s") == 2
    assert sum(line.startswith("rollouts: 5/10 (50%)") for line in lines) == 2
    assert lines[-1] == "labels: 3/6 done in 0 s"  # closed when the context ends


def test_a_terminal_stream_gets_the_bar_not_lines():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Terminal()
    with ProgressReport("rollouts", 4, stream=out) as bar:
        for _ in range(4):
            bar.advance()
    assert "rollouts: 1/4 (25%)" not in out.getvalue() and "done in" not in out.getvalue()
