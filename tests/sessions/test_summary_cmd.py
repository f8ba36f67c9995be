"""lrsim summary DIR: the runs table from the files and the Fig. 13 PNG; bench record runs."""

from __future__ import annotations

import json

from app.cli import main as cli
from app.clock import SimClock
from app.loop import run
from pilot_models.model_pilot import ModelPilot
from sessions.recorder import Recorder
from sessions.runfile import read_run
from sessions.session import Condition, Measurement, Protocol, SessionRunner, Training


def test_summary_table_and_plot(tmp_path, capsys, check_learning_curve):
    proto = Protocol(conditions=(Condition(name="m", input="model", pilot="LFF"),),
                     training=Training(rule="fixed", runs=2), measurement=Measurement(runs=2))
    r = SessionRunner(tmp_path, "S2", protocol=proto)

    def fly(plan, path):
        return run(plan.config, SimClock(), ModelPilot(plan.config),
                   [Recorder(path, plan.meta)], seed=plan.seed, duration_s=7.0)

    r.run_session(fly)
    torn = r.run_path(3)
    torn.write_bytes(torn.read_bytes()[:-3000])  # a torn measurement run
    png = tmp_path / "curve.png"
    assert cli(["summary", str(r.dir), "--plot", str(png), "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    res = json.loads(out[-1])
    assert [x["kind"] for x in res["runs"]] == ["training", "training", "measurement",
                                                "measurement"]
    assert [x["complete"] for x in res["runs"]] == [True, True, False, True]
    for x in res["runs"]:
        m = read_run(r.dir / x["file"]).metrics()
        assert x["rms_ey_m"] == m["rms_ey_m"] and x["max_ey_m"] == m["max_ey_m"]
    assert any(line.startswith("   3  measurement") and " NO " in line for line in out)
    # the plot shows the files: runs 1, 2 training and 4 measurement at their RMS and max,
    # the torn run 3 as a cross at the numbers of what is left of it
    pts: dict[str, list] = {"training": [], "measurement": [], "aborted / excluded": []}
    for x in res["runs"]:
        m = read_run(r.dir / x["file"]).metrics()
        pts[x["kind"] if x["complete"] else "aborted / excluded"].append(
            (x["run"], m["rms_ey_m"], m["max_ey_m"]))
    assert [[p[0] for p in v] for v in pts.values()] == [[1, 2], [4], [3]]
    assert out[0] == "subject S2, session 1, status finished"  # also the plot's title
    check_learning_curve(png, r.dir, out[0], pts)
    assert cli(["summary", str(tmp_path / "nothing")]) == 2


def test_bench_record_runs(capsys):
    assert cli(["bench", "record", "--runs", "1", "--realtime-s", "0.3", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert set(res["loop_ticks_per_s"]) == {"plain", "recorded"}
    assert res["realtime"]["recorded"]["p99_ms"] > 0


def test_learning_curve_of_a_training_only_session_labels_what_is_there():
    """Three training runs: the legend names training only (no "measurement" entry for runs
    that have not happened) and the run axis ticks are whole runs."""
    import matplotlib.pyplot as plt

    from sessions.summary import Row, learning_curve_figure

    rows = [Row(i, f"run-{i:03d}.lrrun", "training", "c", 1.0 / i, 3.0 / i, 6000, True, False,
                "") for i in (1, 2, 3)]
    fig = learning_curve_figure(rows, "S1")
    try:
        fig.canvas.draw()
        labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        assert labels == ["training"]
        ticks = fig.axes[1].get_xticks()
        shown = [t for t in ticks if 0.5 <= t <= 3.5]
        assert shown == [1.0, 2.0, 3.0]
    finally:
        plt.close(fig)
