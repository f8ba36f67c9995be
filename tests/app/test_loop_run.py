"""The one loop: determinism, equality with the batch kernel, sink lifecycle, aborts."""

from __future__ import annotations

import numpy as np
import pytest

from app.clock import SimClock
from app.loop import RunAborted, SinkBase, run
from pilot_models.batch import simulate
from pilot_models.model_pilot import ModelPilot
from plant import channels as ch


class Collect(SinkBase):
    def __init__(self, abort_at: int | None = None, fail_at: int | None = None):
        self.abort_at, self.fail_at = abort_at, fail_at
        self.rows: list[np.ndarray] = []
        self.events: list[tuple[int, str]] = []
        self.outcome = None
        self.started = False

    def start(self, run_info):
        self.started = True
        self.info = run_info

    def on_event(self, k, name, data):
        self.events.append((k, name))

    def on_frame(self, k, frame):
        assert k == len(self.rows)
        self.rows.append(frame.copy())
        if k == self.abort_at:
            raise RunAborted("test abort")
        if k == self.fail_at:
            raise ValueError("sink broke")

    def stats(self):
        return {"collected": len(self.rows)}

    def close(self, outcome):
        self.outcome = outcome


@pytest.mark.parametrize("model", ["FB", "RFF", "LFF", "RLFF"])
def test_loop_equals_batch_kernel(cfg, model):
    sink = Collect()
    run(cfg, SimClock(), ModelPilot(cfg, model, remnant=True), [sink], seed=11)
    loop = np.array(sink.rows)
    batch = simulate(cfg, model, remnant=True, seed=11)
    loop[:, ch.WALL] = 0.0
    assert loop.shape == batch.shape == (6000, ch.N_CHANNELS)
    np.testing.assert_allclose(loop, batch, rtol=0, atol=1e-12)


def test_same_seed_same_run_other_seed_differs(cfg):
    def fly(seed):
        s = Collect()
        run(cfg, SimClock(), ModelPilot(cfg, "RLFF"), [s], seed=seed)
        a = np.array(s.rows)
        a[:, ch.WALL] = 0
        return a

    a, b, c = fly(3), fly(3), fly(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, ch.U], c[:, ch.U])


def test_outcome_metrics_and_events(cfg):
    s = Collect()
    out = run(cfg, SimClock(), ModelPilot(cfg, "FB", remnant=False), [s])
    rows = np.array(s.rows)
    e = rows[500:, ch.E_Y]
    assert out.complete and out.ticks == 6000 and out.reason == "completed"
    assert out.metrics["rms_ey_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    assert out.metrics["max_ey_m"] == np.max(np.abs(e))
    assert out.metrics["samples"] == 5500
    assert (1000, "onset") in s.events and (500, "measurement_start") in s.events
    assert out.timing["collected"] == 6000 and out.timing["late_ticks"] == 0
    assert s.info.channels[-1] == "remnant" and s.info.source["pilot"] == "FB"
    assert np.all(np.diff(rows[:, ch.WALL]) >= 0)


def test_abort_closes_sinks_with_partial_outcome(cfg):
    s = Collect(abort_at=1234)
    out = run(cfg, SimClock(), ModelPilot(cfg), [s])
    assert not out.complete and out.reason == "test abort" and out.ticks == 1234
    assert s.outcome is out and (1234, "abort") in s.events


def test_exception_still_closes_sinks_then_propagates(cfg):
    s = Collect(fail_at=10)
    with pytest.raises(ValueError, match="sink broke"):
        run(cfg, SimClock(), ModelPilot(cfg), [s])
    assert s.outcome is not None and not s.outcome.complete
    assert "ValueError" in s.outcome.reason


def test_duration_longer_than_the_timeline_keeps_hovering(cfg):
    s = Collect()
    out = run(cfg, SimClock(), ModelPilot(cfg, "RLFF", remnant=False), [s], duration_s=70.0)
    rows = np.array(s.rows)
    assert out.ticks == 7000 and out.metrics["samples"] == 6500
    np.testing.assert_allclose(rows[6000:, ch.F_T], 0.0, atol=1e-12)


class BlockKeeper(SinkBase):
    def __init__(self, fail_at_k0: int | None = None):
        self.fail_at_k0 = fail_at_k0
        self.ticks: list[int] = []

    def on_block(self, k0, rows):
        self.ticks.extend(range(k0, k0 + len(rows)))
        if k0 == self.fail_at_k0:
            raise RunAborted("bulk listener aborts")


def test_every_bulk_listener_gets_every_block_even_when_one_aborts(cfg):
    """A sink that aborts the run in on_block must not cost the others that block."""
    first, second = BlockKeeper(fail_at_k0=100), BlockKeeper()
    out = run(cfg, SimClock(), ModelPilot(cfg), [first, second], duration_s=5.0)
    assert not out.complete and out.reason == "bulk listener aborts"
    assert second.ticks == list(range(out.ticks)) == first.ticks
    assert out.ticks == 150  # the block 100..149 was complete when it was handed out
