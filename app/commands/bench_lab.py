"""``lrsim bench lab``: the lab's timing as issue 11 asks for it, measured on this machine
with real ``lrsim run`` processes (a lab measures its own machine before a study).

- beside two CPU-bound processes (started and stopped here, each bounded in time), a
  ``lrsim run --input model`` of ``--seconds`` with the default settings (real-time on), and
  the same with ``--rt-priority 0`` (the named alternative, same load): period error,
  lateness, the verdict; the SDL dummy video driver (no X server), so the display thread's
  own stick-to-flip time is the one that is bounded (``input_to_flip_p99_ms``);
- in a real X window under Xvfb (started here on a free display number; skipped with the
  reason where it cannot start), the same run at 1280x720 with the out-of-the-window scene
  and the default settings: periods, frames presented a second, frame ages.

The targets of the issue are printed beside the figures; the JSON line holds every run's
timing. A figure on a machine shared with other work is that machine's: say so with it."""

from __future__ import annotations

import argparse

from app.commands.bench_harness import Bench, Case, Column, Ratio, Report, Table, measure

#: Issue 11's targets.
TARGETS = {
    "load": {"period_err_p99_ms": 0.1, "period_err_max_ms": 2.0, "verdict": "ok"},
    "xvfb": {"period_max_ms": 12.0, "period_err_p99_ms": 0.5, "frames_presented_per_s": 50.0},
    "input_to_flip_p99_ms": 4.0,
}

HOG = ("import signal, sys; signal.alarm(int(sys.argv[1]))\n"
       "while True:\n    pass\n")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=20.0,
                   help="length of every run (default 20)")
    p.add_argument("--no-xvfb", action="store_true", help="leave out the X window run")


def lrsim_run(seconds: float, extra: list[str], env: dict, folder: str) -> dict:
    """One ``lrsim run --input model --json`` in a process of its own; its result."""
    import json
    import os
    import subprocess
    import sys

    from app.errors import UsageError

    cfg = os.path.join(folder, "lab.yaml")
    with open(cfg, "w", encoding="utf-8") as f:
        f.write("display: {score_seconds: 0.0}\n")  # no score screen to wait through
    p = subprocess.run(
        [sys.executable, "-m", "app", "run", "--input", "model", "--duration", f"{seconds:g}",
         "--config", cfg, "--json", *extra],
        capture_output=True, text=True, env={**os.environ, **env}, timeout=seconds + 120,
    )
    if p.returncode != 0:
        raise UsageError(f"lrsim bench lab: lrsim run {' '.join(extra)} failed "
                         f"(exit {p.returncode}): {p.stderr.strip().splitlines()[-1:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


class Hogs:
    """Two CPU-bound processes for the length of one run (each ends itself after
    ``seconds`` + 60 s even if this process dies)."""

    def __init__(self, seconds: float, n: int = 2) -> None:
        self.seconds = seconds
        self.n = n
        self.procs: list = []

    def __enter__(self) -> Hogs:
        import subprocess
        import sys

        self.procs = [subprocess.Popen([sys.executable, "-c", HOG, str(int(self.seconds) + 60)])
                      for _ in range(self.n)]
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait()


def figures(res: dict) -> dict:
    t = res["timing"]
    out = {k: float(t[k]) for k in ("period_err_p99_ms", "period_err_max_ms",
                                    "lateness_max_ms", "input_to_flip_p99_ms")
           if t.get(k) is not None}
    out["late_ticks"] = float(t.get("late_ticks") or 0)
    out["period_max_ms"] = float(t["mean_period_ms"] + t["period_err_max_ms"])
    for k in ("frames_presented_per_s", "frame_age_p50_ms", "frame_age_p99_ms"):
        if t.get(k) is not None:
            out[k] = float(t[k])
    out["verdict_level"] = float(("ok", "degraded", "invalid").index(res["verdict"]))
    return out


def measure_lab(args: argparse.Namespace) -> Report:
    import tempfile

    from app.errors import UsageError

    if not (1.0 <= args.seconds <= 600.0):
        raise UsageError(f"--seconds {args.seconds}: must be within 1..600")
    dummy = {"SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    runs: dict[str, list[dict]] = {}
    folder = tempfile.mkdtemp(prefix="lrsim-bench-lab-")

    def loaded(key: str, extra: list[str]):
        def fn(_: int) -> dict:
            with Hogs(args.seconds):
                res = lrsim_run(args.seconds, extra, dummy, folder)
            runs.setdefault(key, []).append(res)
            return figures(res)
        return fn

    cases = [Case("rt", "default (real time), 2 CPU hogs", loaded("rt", [])),
             Case("normal", "--rt-priority 0, 2 CPU hogs", loaded("normal",
                                                                  ["--rt-priority", "0"]))]
    res = measure([Case(c.key, c.label, c.fn, timed=False) for c in cases], args.repeats)
    cols = [Column("p99 |T-dt| ms", "period_err_p99_ms", ".3f"),
            Column("max |T-dt| ms", "period_err_max_ms", ".2f"),
            Column("late", "late_ticks", ".0f"),
            Column("stick->flip p99 ms", "input_to_flip_p99_ms", ".2f"),
            Column("verdict 0/1/2", "verdict_level", ".0f")]
    tables = [Table(f"lrsim run --input model, {args.seconds:g} s, SDL dummy driver, beside two "
                    "CPU-bound processes (medians over the repeats):", res, cols,
                    first="settings", spread="period_err_p99_ms",
                    ratios=[Ratio("normal", "rt", "p99 period error, normal / real time",
                                  ("normal_over_rt", "period_err_p99_ms"),
                                  "period_err_p99_ms", fmt=".1f")])]
    notes = []
    out: dict = {"seconds": args.seconds, "targets": TARGETS, "runs": {}}
    tg = TARGETS["load"]
    for key in ("rt", "normal"):
        out["runs"][key] = [{"verdict": r["verdict"], "verdict_reasons": r["verdict_reasons"],
                             "timing": r["timing"]} for r in runs[key]]
    rt = runs["rt"][-1]
    meets_a = all(r["timing"]["period_err_p99_ms"] <= tg["period_err_p99_ms"]
                  and r["timing"]["period_err_max_ms"] <= tg["period_err_max_ms"]
                  and r["verdict"] == "ok" for r in runs["rt"])
    meets_a0 = all(r["verdict"] in ("degraded", "invalid") for r in runs["normal"])
    meets_c = all(r["timing"]["input_to_flip_p99_ms"] <= TARGETS["input_to_flip_p99_ms"]
                  for r in runs["rt"])
    notes.append(f"  verdicts: real time {[r['verdict'] for r in runs['rt']]} (priority "
                 f"{rt['timing']['priority']}, memory {rt['timing']['memory_lock']}); "
                 f"--rt-priority 0 {[r['verdict'] for r in runs['normal']]}")
    notes.append(f"  target (a) p99 <= {tg['period_err_p99_ms']} ms, worst <= "
                 f"{tg['period_err_max_ms']} ms, ok: {'met' if meets_a else 'NOT met'}; "
                 f"--rt-priority 0 degraded or invalid: {'met' if meets_a0 else 'NOT met'}")
    notes.append(f"  target (c) stick->flip p99 <= {TARGETS['input_to_flip_p99_ms']} ms under "
                 f"the dummy driver: {'met' if meets_c else 'NOT met'}")
    out["met"] = {"a": meets_a, "a_normal": meets_a0, "c": meets_c}
    if not args.no_xvfb:
        tables_x, notes_x, out_x = measure_xvfb(args, folder)
        tables += tables_x
        notes += notes_x
        out.update(out_x)
    import shutil

    shutil.rmtree(folder, ignore_errors=True)
    return Report(tables, notes, out)


def measure_xvfb(args: argparse.Namespace, folder: str):
    """The run in a real X window: Xvfb started here (the test fixture's way)."""
    import shutil
    import subprocess
    import tempfile
    import time
    from pathlib import Path

    exe = shutil.which("Xvfb")
    if exe is None:
        return [], ["  (b) X window: skipped, Xvfb is not installed (apt-get install xvfb)"], {}
    proc = display = None
    for n in range(150, 190):
        if Path(f"/tmp/.X{n}-lock").exists() or Path(f"/tmp/.X11-unix/X{n}").exists():
            continue
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen([exe, f":{n}", "-screen", "0", "1920x1080x24", "-nolisten",
                                 "tcp"], stdout=subprocess.DEVNULL, stderr=err)
        for _ in range(100):
            if proc.poll() is not None or Path(f"/tmp/.X11-unix/X{n}").exists():
                break
            time.sleep(0.05)
        if proc.poll() is None:
            display = f":{n}"
            break
    if display is None:
        return [], ["  (b) X window: skipped, Xvfb did not start"], {}
    results: list[dict] = []
    try:
        env = {"DISPLAY": display, "SDL_VIDEODRIVER": "x11"}

        def fn(_: int) -> dict:
            res = lrsim_run(args.seconds, ["--scene", "outside"], env, folder)
            results.append(res)
            return figures(res)

        res = measure([Case("xvfb", "default (real time), Xvfb 1280x720 outside", fn,
                            timed=False)], args.repeats)
    finally:
        proc.terminate()
        proc.wait(5)
    tg = TARGETS["xvfb"]
    cols = [Column("max period ms", "period_max_ms", ".2f"),
            Column("p99 |T-dt| ms", "period_err_p99_ms", ".3f"),
            Column("frames/s", "frames_presented_per_s", ".1f"),
            Column("age p50 ms", "frame_age_p50_ms", ".1f"),
            Column("age p99 ms", "frame_age_p99_ms", ".1f"),
            Column("stick->flip p99 ms", "input_to_flip_p99_ms", ".1f")]
    table = Table(f"lrsim run --input model, {args.seconds:g} s, in an X window (Xvfb):", res,
                  cols, first="settings", spread="period_err_p99_ms")
    meets = all(r["timing"]["mean_period_ms"] + r["timing"]["period_err_max_ms"]
                <= tg["period_max_ms"]
                and r["timing"]["period_err_p99_ms"] <= tg["period_err_p99_ms"]
                and r["timing"]["frames_presented_per_s"] >= tg["frames_presented_per_s"]
                for r in results)
    t = results[-1]["timing"]
    notes = [f"  target (b) no period > {tg['period_max_ms']:g} ms, p99 <= "
             f"{tg['period_err_p99_ms']} ms, >= {tg['frames_presented_per_s']:g} frames/s: "
             f"{'met' if meets else 'NOT met'} (render p50 {t['render_p50_ms']:.1f} ms: the "
             f"flip waits for the X server; display thread {t['display_priority']})"]
    return [table], notes, {"xvfb": [{"verdict": r["verdict"], "timing": r["timing"]}
                                     for r in results], "met_b": meets}


BENCH = Bench("the lab's timing beside CPU load and in an X window (issue 11's targets)",
              measure_lab, add_arguments, repeats=1, max_repeats=5,
              repeats_help="runs of every case")
