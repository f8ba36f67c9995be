"""How closely the platform followed the cue, from a bridge log (``lrsim bridge --log``).

The reference is the cue itself at the instant of each bridge tick, taken from the messages
alone: each tick's line names the newest message (``seq``, ``msg_t``, its pose) and its age
(``msg_age_ms``, from its stamp), so every message's send time is known on the bridge's
clock; the simulator's time origin T0 on that clock is where its punctual ticks were sent
(the 1st percentile of send time - t, so a late tick does not move it), and the cue at a
tick's instant tau = t_bridge - T0 is interpolated between the messages around tau (linear:
the cue's acceleration over 10 ms moves it by microradians). It is independent of the bridge's
own extrapolation: the message after tau was not there yet when the bridge acted.

Also the literal comparison with the newest message's pose (``msg_roll``, ``msg_lateral``),
which includes the cue's own motion over the message's age (|rate| x age), not only tracking.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """Every JSON line of a bridge log."""
    return [json.loads(x) for x in Path(path).read_text().splitlines() if x.strip()]


def run_ticks(lines: list[dict[str, Any]], t_from: float = 0.05) -> list[dict[str, Any]]:
    """The ticks that act on a run message at run time >= ``t_from``, up to the first tick that
    holds the run's last message, not included (the run's last message and ``end`` can come
    in one bridge tick: that one fades)."""
    ticks = [r for r in lines if r.get("kind") == "tick" and r.get("msg_t") is not None
             and r.get("msg_age_ms") is not None and r["msg_t"] >= t_from]
    if not ticks:
        return []
    last = max(r["seq"] for r in ticks)
    end = next(i for i, r in enumerate(ticks) if r["seq"] == last)
    return ticks[:end]


def _stats(x: np.ndarray, scale: float) -> dict[str, float]:
    a = np.abs(x) * scale
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def tracking(lines: list[dict[str, Any]], t_from: float = 0.05) -> dict[str, Any]:
    """The pose sent to the platform against the cue at the same instant and against the
    newest message, over the run's ticks: p50/p99/max of |error| (mrad, mm), the ticks'
    states, the messages' ages and the simulator's send lag."""
    run = run_ticks(lines, t_from)
    if len(run) < 4:
        raise ValueError(f"only {len(run)} bridge ticks act on run messages")
    # the ticks' instants on one clock (``clock``: ``t`` shifted by the bridge's resyncs)
    t = np.array([r.get("clock", r["t"]) for r in run])
    age = np.array([r["msg_age_ms"] for r in run]) * 1e-3
    seq = np.array([r["seq"] for r in run])
    _, first = np.unique(seq, return_index=True)
    m_t = np.array([run[i]["msg_t"] for i in first])
    sent = (t - age)[first]  # each message's stamp on the bridge's clock
    t0 = float(np.percentile(sent - m_t, 1))
    m_roll = np.array([run[i]["msg_roll"] for i in first])
    m_lat = np.array([run[i]["msg_lateral"] for i in first])
    tau = t - t0
    inside = tau <= m_t[-1]  # the cue at tau needs the message after it
    roll = np.array([r["roll"] for r in run])
    lat = np.array([r["lateral"] for r in run])
    ref_roll = np.interp(tau, m_t, m_roll)
    ref_lat = np.interp(tau, m_t, m_lat)
    lit_roll = roll - np.array([r["msg_roll"] for r in run])
    lit_lat = lat - np.array([r["msg_lateral"] for r in run])
    return {
        "ticks": len(run),
        "ticks_compared": int(inside.sum()),
        "messages": int(first.size),
        "states": sorted({r["state"] for r in run}),
        "roll_mrad": _stats((roll - ref_roll)[inside], 1e3),
        "lateral_mm": _stats((lat - ref_lat)[inside], 1e3),
        "roll_vs_message_mrad": _stats(lit_roll, 1e3),
        "lateral_vs_message_mm": _stats(lit_lat, 1e3),
        "age_ms": _stats(age, 1e3),
        "send_lag_ms": _stats(sent - m_t - t0, 1e3),
    }


def stream_silences(lines: list[dict[str, Any]], state: str | None = "TRACKING"
                    ) -> dict[str, Any]:
    """The longest silences of the stream as the bridge saw it, over the ticks in ``state``
    (None: every tick that holds a message), in ms with the bridge clock where they ended:

    - ``send_gap``: between the sends of consecutive messages (seq n and n + 1, both logged:
      each tick logs its newest message, whose send time on the bridge's clock is ``clock -
      msg_age_ms``). When the bridge took several messages in one tick (it stalled) the ones
      between are not logged: ``send_gap_upper`` also counts such steps, whole (an upper
      bound: it includes the messages in between);
    - ``arrival_gap``: between the ticks that received a message (bridge-tick resolution; a
      stall of the bridge itself shows here too, see the footer's ``overruns``);
    - ``ready_*``: the same over the gaps that end in a ``ready`` message (``msg_t`` 0: the
      start pose between runs); ``handover_send_gap``: the steps where the stream went from
      ``ready`` to a run's messages or back.

    None where there is no such gap."""
    ticks = [r for r in lines if r.get("kind") == "tick" and r.get("seq") is not None
             and r.get("msg_age_ms") is not None and (state is None or r["state"] == state)]
    arrivals = [r for r in ticks if r.get("arrival_age_ms") is not None]
    sends: list[tuple[float, float, int]] = []  # (send time s, msg_t, seq) of each new seq
    for r in ticks:
        if not sends or r["seq"] != sends[-1][2]:
            sends.append((r["clock"] - r["msg_age_ms"] / 1e3, r["msg_t"], r["seq"]))

    def worst(pairs) -> dict[str, Any] | None:
        best = None
        for gap, at in pairs:
            if best is None or gap * 1e3 > best["ms"]:
                best = {"ms": round(gap * 1e3, 3), "at_clock": round(at, 4)}
        return best

    steps = [(a, b) for a, b in zip(sends, sends[1:]) if b[2] > a[2]]
    exact = [(a, b) for a, b in steps if b[2] == a[2] + 1]
    ready = [(a, b) for a, b in exact if b[1] == 0.0]
    hand = [(a, b) for a, b in steps if (a[1] == 0.0) != (b[1] == 0.0) or b[1] < a[1]]
    arr = list(zip(arrivals, arrivals[1:]))
    return {
        "messages": len(sends),
        "send_gap": worst((b[0] - a[0], b[0]) for a, b in exact),
        "send_gap_upper": worst((b[0] - a[0], b[0]) for a, b in steps),
        "ready_send_gap": worst((b[0] - a[0], b[0]) for a, b in ready),
        "handover_send_gap": worst((b[0] - a[0], b[0]) for a, b in hand),
        "arrival_gap": worst((b["clock"] - a["clock"], b["clock"]) for a, b in arr),
        "ready_arrival_gap": worst((b["clock"] - a["clock"], b["clock"]) for a, b in arr
                                   if b["msg_t"] == 0.0),
    }


__all__ = ["read_log", "run_ticks", "stream_silences", "tracking"]
