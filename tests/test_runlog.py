"""The run log: progress at the promised rate, each gauge decision once, summaries that read back.

Driven by a fake clock and stand-ins for the simulation and the gauge controller, so the
counts are exact: with progress due every 60 s and steps 7 s apart, 600 s of wall time give
floor(600 / 63) = 9 lines (a line is due at the first step 60 s or more after the last one).
"""

import math
import types

import pytest

from sphflow.io.runlog import RunLog, format_duration, read_summaries


class Clock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


def fake_sim(time_s, steps):
    state = types.SimpleNamespace(n_active=1200, n_total=1500)
    return types.SimpleNamespace(time=time_s, steps=steps, particle_steps=1200 * steps, state=state)


def fake_controller():
    return types.SimpleNamespace(history=[], done=False, outcome="running", h0=0.09, corrections=0,
                                 max_corrections=3, next_reading_s=math.nan, column=types.SimpleNamespace(particles=40))


def summary(rid="abc", steps=10):
    return {"run_id": rid, "flow_class": 1, "steps": steps, "simulated_time_s": 0.5, "wall_time_s": 3725.0,
            "failure_reason": "", "beta": float("nan")}


def test_progress_lines_come_at_the_promised_rate(tmp_path):
    clock = Clock()
    log = RunLog(tmp_path / "run.log", every_s=60.0, clock=clock)
    log.start("abc", fake_sim(0.0, 0), dp=0.0045, t_end=1.5, threads=2)
    for step in range(1, 87):  # 86 steps of 7 s: 602 s
        clock.now += 7.0
        log.update(fake_sim(0.01 * step, step), t_end=1.5)
    lines = (tmp_path / "run.log").read_text().splitlines()
    progress = [line for line in lines if "steps/s" in line]
    assert len(progress) == 9
    assert "run abc started: 1200 particles (1500 slots), dp = 0.0045 m, t_end = 1.5 s, 2 numba threads" in lines[0]
    # the first line is due at 63 s (step 9, t = 0.09 s): 1.41 s simulated left at 0.09 s per 63 s
    assert "t = 0.090/1.5 s, 9 steps, 0.1 steps/s" in progress[0]
    assert "wall 0:01:03, at most 0:16:27 left" in progress[0]


def test_each_gauge_decision_is_written_once(tmp_path):
    log = RunLog(tmp_path / "run.log", every_s=1e9, clock=Clock())
    controller = fake_controller()
    log.update(fake_sim(0.1, 1), 1.5, controller)
    controller.history.append({"time_s": 0.4, "particles_per_slice": 40, "gauge_depth_m": 0.083,
                               "gauge_depth_std_m": 0.002})
    controller.column.particles, controller.corrections, controller.next_reading_s = 43, 1, 0.81
    for _ in range(3):
        log.update(fake_sim(0.4, 2), 1.5, controller)
    controller.history.append({"time_s": 0.7, "particles_per_slice": 43, "gauge_depth_m": 0.0893,
                               "gauge_depth_std_m": 0.001})
    controller.done, controller.outcome, controller.column.particles, controller.corrections = True, "matched", 43, 1
    for _ in range(3):
        log.update(fake_sim(0.7, 3), 1.5, controller)
    text = (tmp_path / "run.log").read_text()
    assert text.count("gauge match at t") == 2
    assert "column of 40 particles per slice gives gauge depth 0.0830 m (std 0.0020 m; target h0 = 0.0900 m)" in text
    assert text.count("gauge match matched; column of 43 particles per slice after 1 corrections") == 1
    # what the reading at 0.4 s made the match do, once
    assert text.count("gauge match: column changed to 43 particles per slice (correction 1 of at most 3); "
                      "the next reading ends at t = 0.810 s") == 1


def test_retried_run_keeps_both_summaries(tmp_path):
    path = tmp_path / "run.log"
    path.write_text("--- infrastructure failure of run abc\nTraceback: lost mount\n")
    for steps in (10, 20):
        log = RunLog(path, clock=Clock())
        log.finish(summary(steps=steps), "helical")
    assert [s["steps"] for s in read_summaries(path)] == [10, 20]
    text = path.read_text()
    assert text.startswith("--- infrastructure failure") and "ended: helical after 20 steps, t = 0.500 s, wall 1:02:05" in text
    assert read_summaries(path)[0]["beta"] != read_summaries(path)[0]["beta"]  # NaN survives the round trip


@pytest.mark.parametrize("seconds, text", [(0, "0:00:00"), (59.6, "0:01:00"), (3725, "1:02:05"),
                                           (90061, "25:01:01"), (float("inf"), "?")])
def test_format_duration(seconds, text):
    assert format_duration(seconds) == text
