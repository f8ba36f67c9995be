"""The timing verdict of a run (sessions/quality.py), on recorded timing records: what makes
a run ok, degraded or invalid, with the numbers; and that a real run's footer, --json and the
terminal carry it."""

from __future__ import annotations

import json

import pytest

from sessions.quality import Quality, judge

Q = Quality()
#: A 20 s run's timing as the wall clock and the display record it (lrsim run --json).
CLEAN = {"clock": "wall", "late_ticks": 0, "lateness_max_ms": 0.02, "period_err_p99_ms": 0.01,
         "frames_presented": 2000, "frames_presented_per_s": 100.0, "motion_connected": True,
         "motion_dropped": 0}


@pytest.mark.parametrize("change, motion, verdict, words", [
    ({}, False, "ok", None),
    ({"late_ticks": 1, "lateness_max_ms": 2.4}, False, "degraded", "1 late ticks of 2000"),
    ({"late_ticks": 0, "lateness_max_ms": 1.9}, False, "ok", None),
    # the measured normal-priority run next to load: 54 late, the worst 84 ms late
    ({"late_ticks": 54, "lateness_max_ms": 84.0}, False, "invalid", "84.0 ms late"),
    ({"late_ticks": 21, "lateness_max_ms": 3.0}, False, "invalid", "21 late ticks of 2000"),
    ({"late_ticks": 20, "lateness_max_ms": 3.0}, False, "degraded", "3.0 ms late"),
    # the display beside the loop presents the newest frame at the rate it can: below
    # quality.display_min_fps (50) the run is display_fallback (degraded)
    ({"frames_presented": 980, "frames_presented_per_s": 49.0}, False, "degraded",
     "presented 49.0 frames a second (980 frames; limit 50)"),
    ({"frames_presented": 1000, "frames_presented_per_s": 50.0}, False, "ok", None),
    ({"frames_presented": 0, "frames_presented_per_s": float("nan")}, False, "degraded",
     "presented nan frames a second (0 frames"),
    ({"frames_presented": None, "frames_presented_per_s": None}, False, "ok", None),  # no window
    ({"motion_connected": False}, True, "invalid", "not connected"),
    ({"motion_connected": False}, False, "ok", None),  # no motion asked for
    ({"motion_dropped": 3}, True, "invalid", "3 motion messages dropped"),
])
def test_verdicts_of_recorded_timings(change, motion, verdict, words):
    v = judge({**CLEAN, **change}, Q, ticks=2000, motion=motion)
    assert v["verdict"] == verdict
    if words:
        assert any(words in r for r in v["verdict_reasons"]), v
    else:
        assert v["verdict_reasons"] == []


def test_the_simulated_clock_has_nothing_to_judge_and_thresholds_are_the_configs():
    assert judge({"clock": "simulated", "late_ticks": 99}, Q, ticks=100)["verdict"] == "ok"
    lax = Quality(display_fallback="ok", degraded_max_late_ms=10.0, invalid_max_late_ms=100.0)
    v = judge({**CLEAN, "lateness_max_ms": 84.0, "frames_presented_per_s": 5.0}, lax,
              ticks=2000)
    assert v["verdict"] == "degraded" and len(v["verdict_reasons"]) == 1


def test_a_bad_threshold_is_one_line_with_the_file(tmp_path):
    from app.config import load_config
    from plant.errors import ConfigError

    f = tmp_path / "q.yaml"
    f.write_text("quality:\n  invalid_max_late_ms: 1.0\n")
    with pytest.raises(ConfigError, match=r"q.yaml:\d+: quality.invalid_max_late_ms"):
        load_config(f)


def test_a_real_run_carries_its_verdict_in_footer_json_and_terminal(tmp_path, capsys):
    from app.cli import main
    from sessions.runfile import read_run

    rec = tmp_path / "r.lrrun"
    assert main(["headless", "--realtime", "--duration", "0.5", "--record", str(rec),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    foot = read_run(rec).footer["timing"]
    assert res["verdict"] in ("ok", "degraded", "invalid")
    assert foot["verdict"] == res["verdict"] == res["timing"]["verdict"]
    assert foot["verdict_reasons"] == res["verdict_reasons"]
    assert main(["headless", "--realtime", "--duration", "0.5"]) == 0
    assert "timing verdict: " in capsys.readouterr().out
    assert main(["headless", "--duration", "0.5", "--json"]) == 0  # simulated clock
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["verdict"] == "ok"


def test_a_session_repeats_an_invalid_run_when_the_protocol_says_so(tmp_path, cfg):
    """Real wall-clock runs; the second is judged with zero tolerance (any lateness at all is
    invalid), so its verdict is invalid: with repeat_invalid it does not count and one more
    measurement run is flown; session.yaml records every verdict."""
    import yaml

    from app.runs import RunSpec, fly
    from sessions.session import Measurement, Protocol, SessionRunner, Training

    strict = {"quality.degraded_max_late_ms": 0.0, "quality.invalid_max_late_ms": 0.0}
    # the other runs: nothing this shared machine does to a 0.5 s run makes them invalid
    lenient = {"quality.invalid_late_fraction": 1.0, "quality.invalid_max_late_ms": 1e6,
               "quality.display_fallback": "ok"}
    proto = Protocol(training=Training(rule="fixed", runs=1), measurement=Measurement(runs=2),
                     repeat_invalid=True)
    c = cfg.replace(**{"timing.measurement_start_s": 0.2, **lenient})
    runner = SessionRunner(tmp_path, "Q1", protocol=proto, config=c)

    def fly_plan(plan, path):
        pc = plan.config.replace(**strict) if plan.number == 2 else plan.config
        return fly(RunSpec(pc, input="model", seed=plan.seed, duration_s=0.5, realtime=True,
                           record=str(path), meta=plan.meta))

    done = runner.run_session(fly_plan)
    assert [(e["kind"], e["verdict"] == "invalid") for e in done] == [
        ("training", False), ("measurement", True), ("measurement", False),
        ("measurement", False)]
    assert runner.status == "finished" and len(runner.counted("measurement")) == 2
    side = yaml.safe_load((runner.dir / "session.yaml").read_text())
    assert side["runs"][1]["verdict"] == "invalid"
    from sessions.summary import format_table, session_rows

    rows, _ = session_rows(runner.dir)
    assert [r.verdict == "invalid" for r in rows] == [False, True, False, False]
    table = format_table(rows).splitlines()
    assert "timing" in table[0] and " invalid " in table[2] and " invalid " not in table[3]
    # without the protocol option the invalid run counts like any other
    proto2 = Protocol(training=Training(rule="fixed", runs=1), measurement=Measurement(runs=2))
    r2 = SessionRunner(tmp_path, "Q2", protocol=proto2, config=c)
    assert len(r2.run_session(fly_plan)) == 3


@pytest.mark.parametrize("speed, verdict", [(20.0, "ok"), (1.0, "degraded"), (None, "degraded")])
def test_a_replay_faster_than_real_time_is_not_judged_by_the_display_rule(speed, verdict):
    """lrsim replay --speed 20 shows ~33 frames a second (its loop runs 2000 ticks a second
    beside the window): the rule for a subject's display (50) does not apply to it, and the
    reasons say so; at real time the same rate is degraded."""
    rec = {**CLEAN, "frames_presented": 33, "frames_presented_per_s": 33.0}
    if speed is not None:
        rec["speed"] = speed
    v = judge(rec, Q, ticks=2000)
    assert v["verdict"] == verdict, v
    if speed == 20.0:
        assert v["verdict_reasons"] == [
            "display not judged: a replay at 20x real time (33.0 frames a second)"]
    # the ticks are judged at any speed
    late = judge({**rec, "late_ticks": 1, "lateness_max_ms": 2.4}, Q, ticks=2000)
    assert late["verdict"] == "degraded"


@pytest.mark.parametrize("speed, fps, verdict", [(0.25, 24.0, "ok"), (0.25, 10.0, "degraded"),
                                                 (0.5, 26.0, "ok"), (0.5, 20.0, "degraded")])
def test_a_replay_slower_than_real_time_is_asked_for_its_share_of_frames(speed, fps, verdict):
    """At 0.25x the loop hands the display 25 frames a second: 24 presented is as good as 96
    of 100 at real time, not a display below 50; 10 (40 %) is below the rule's share."""
    v = judge({**CLEAN, "frames_presented": int(fps * 10), "frames_presented_per_s": fps,
               "speed": speed}, Q, ticks=1000)
    assert v["verdict"] == verdict, v
    if verdict == "degraded":
        assert v["verdict_reasons"] == [
            f"degraded: the display presented {fps:.1f} frames a second at {speed:g}x real time "
            f"({int(fps * 10)} frames; limit {50 * speed:g})"]
