"""``lrsim simulate-study --data DATA --subjects FB,LFF,RLFF,RLFF``: a whole study without a
lab. One simulated subject per listed pilot set (S01, S02, ... in that order), each a real
session folder ``DATA/sub-<ID>/ses-01`` written by the same code as a lab session: the
session runner (``sessions.session.SessionRunner``) plans every run from the protocol, and
each run is flown by the run builder (``app.runs.fly``) with the model pilot and remnant,
the plan's seed, config and metadata, recorded to the plan's path. ``lrsim summary``,
``replay --verify``, ``export`` and ``analyze`` then work on it as on lab data.

The learning model. A subject's n-th training run (n = 1, 2, ...) is flown at progress
``p = 1 - exp(-(n - 1) / TAU_RUNS)`` from a novice towards the subject's pilot set:

* feedforward gains K_t_y, K_t_phi: ``p`` times the set's (the novice flies pure feedback);
* lateral feedback gain K_e_y: ``NOVICE_K_E_Y + (1 - NOVICE_K_E_Y) p`` times pilot.K_e_y;
* remnant intensity: ``1 + (NOVICE_REMNANT - 1)(1 - p)`` times remnant.intensity.

Training ends by the protocol's rule, decided by the runner exactly as in the lab (the
plateau of RMS(e_y), or a fixed count); where the lab asks the experimenter to confirm the
plateau (reached, or training at max_runs), the simulation confirms. The measurement runs
are then flown with the final values: the subject's set and the config's K_e_y and remnant.

Nothing of this is hidden state: a training run's own config (its file's header) holds a
pilot set ``<SET>-t<NN>`` with its gains (``pilot.model`` names it), its ``pilot.K_e_y`` and
its ``remnant.intensity``, and its header's run map has a ``simulated`` entry with the
stage, n, p and the values; so ``lrsim replay --verify`` re-simulates every run, training
or measurement, from its file alone. Seeds: subject i (0-based) of ``--seed N`` has
``seed_base = N * 100000000 + (i + 1) * 100000`` (kept in session.yaml), and run r of session
s has seed ``seed_base + 1000 s + r``: no two runs of a study share a noise sequence.
An interrupted study resumes where it stopped when the same command is given again.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

from app.commands.common import add_config_arg

HELP = ("a whole study of simulated subjects (one per pilot set): training until the "
        "protocol's plateau, then measurement runs, as real session folders")
#: Training runs over which the novice's distance to the final values falls by 1/e.
TAU_RUNS = 4.0
#: The novice's lateral feedback gain, as a fraction of pilot.K_e_y.
NOVICE_K_E_Y = 0.5
#: The novice's remnant intensity, as a multiple of remnant.intensity.
NOVICE_REMNANT = 4.0
#: Seeds: subject i gets its own block of 100000 (sessions 1-99 x runs 1-999 fit in it).
SEED_PER_SUBJECT = 100_000
SEED_PER_STUDY = 100_000_000
MAX_SUBJECTS = 99


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate-study", help=HELP,
        description="One simulated subject per pilot set of --subjects (S01, S02, ... in "
        "that order), each a session folder DATA/sub-<ID>/ses-01 written by the session "
        "runner and the run builder, as in the lab. Training runs improve towards the "
        "subject's set: the n-th is flown at progress p = 1 - exp(-(n-1)/4), with the "
        "feedforward gains at p times the set's, the lateral feedback gain K_e_y from half "
        "towards its value and the remnant intensity from 4x towards its calibrated value; "
        "training ends by the protocol's rule (plateau of RMS(e_y), confirmed automatically; "
        "or a fixed count); then the measurement runs fly with the final values (the set "
        "itself, the config's K_e_y and remnant). Every run's header holds its own values, "
        "so 'lrsim replay --verify' re-simulates each one. Given again, the same command "
        "resumes an interrupted study.",
    )
    p.add_argument("--data", required=True, metavar="DATA", help="study folder to write")
    p.add_argument("--subjects", required=True, metavar="SET,SET,...",
                   help="one pilot set per subject, e.g. FB,LFF,RLFF,RLFF (sets of the "
                   "config's pilot.sets)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="study seed (default 0): subject i's runs use seeds "
                   "N*100000000 + (i+1)*100000 + 1000*session + run")
    p.add_argument("--protocol", metavar="P.yaml", default=None,
                   help="protocol (training rule, measurement runs, conditions); default the "
                   "lab's default: plateau of the last 5 training runs within 10 %%, "
                   "10 measurement runs. Every condition is flown with the model pilot of "
                   "the subject's set")
    add_config_arg(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.set_defaults(func=main)


# ----------------------------------------------------------------------------- learning


def progress(n: int) -> float:
    """How far the n-th training run (n >= 1) is from the novice (0) to the final values (1)."""
    return 1.0 - math.exp(-(n - 1) / TAU_RUNS)


def training_stage(cfg, set_name: str, n: int):
    """The config, pilot set name and header record of a subject's n-th training run:
    ``cfg`` with the stage's pilot set ``<SET>-t<NN>`` (``pilot.model`` names it), K_e_y
    and remnant intensity (module docstring)."""
    from pilot_models.config import FeedforwardSet

    p = progress(n)
    final = cfg.pilot.sets[set_name]
    name = f"{set_name}-t{n:02d}"
    ff = FeedforwardSet(p * final.K_t_y, p * final.K_t_phi)
    k_e_y = (NOVICE_K_E_Y + (1.0 - NOVICE_K_E_Y) * p) * cfg.pilot.K_e_y
    intensity = (1.0 + (NOVICE_REMNANT - 1.0) * (1.0 - p)) * cfg.remnant.intensity
    pilot = dataclasses.replace(cfg.pilot, sets={**cfg.pilot.sets, name: ff}, model=name,
                                K_e_y=k_e_y)
    run_cfg = dataclasses.replace(cfg, pilot=pilot,
                                  remnant=dataclasses.replace(cfg.remnant, intensity=intensity))
    return run_cfg, name, _record("training", set_name, p, ff.K_t_y, ff.K_t_phi, k_e_y,
                                  intensity, n)


def final_stage(cfg, set_name: str):
    """The measurement runs' config (the plan's: the subject's set, K_e_y and remnant of
    the config), set name and header record."""
    ff = cfg.pilot.sets[set_name]
    return cfg, set_name, _record("measurement", set_name, 1.0, ff.K_t_y, ff.K_t_phi,
                                  cfg.pilot.K_e_y, cfg.remnant.intensity, None)


def _record(stage, set_name, p, k_t_y, k_t_phi, k_e_y, intensity, n) -> dict:
    return {
        "by": "lrsim simulate-study", "stage": stage, "set": set_name, "training_run": n,
        "progress": p, "K_t_y": k_t_y, "K_t_phi": k_t_phi, "K_e_y": k_e_y,
        "remnant_intensity": intensity,
        "learning_model": f"p = 1 - exp(-(n - 1)/{TAU_RUNS:g}); K_t = p K_t(set); K_e_y = "
        f"({NOVICE_K_E_Y:g} + {1 - NOVICE_K_E_Y:g} p) K_e_y; intensity = (1 + "
        f"{NOVICE_REMNANT - 1:g} (1 - p)) intensity",
    }


def subject_protocol(protocol, set_name: str):
    """The protocol with every condition flown by the model pilot of ``set_name``. The
    conditions keep their names (subjects are compared condition by condition), except one
    named after the input it has in the lab (the default protocol's "joystick"), which is
    named "model" unless another condition is."""
    names = [c.name for c in protocol.conditions]
    conds = []
    for c in protocol.conditions:
        name = "model" if c.name == c.input and "model" not in names else c.name
        names[names.index(c.name)] = name
        conds.append(dataclasses.replace(c, name=name, input="model", pilot=set_name))
    training = protocol.training
    if training.condition in [c.name for c in protocol.conditions]:
        i = [c.name for c in protocol.conditions].index(training.condition)
        training = dataclasses.replace(training, condition=conds[i].name)
    return dataclasses.replace(protocol, conditions=tuple(conds), training=training)


def seed_base(study_seed: int, index: int) -> int:
    return study_seed * SEED_PER_STUDY + (index + 1) * SEED_PER_SUBJECT


def parse_subjects(text: str, cfg) -> list[str]:
    """``FB,LFF,RLFF,RLFF`` -> the sets, each checked against the config's pilot.sets."""
    from app.errors import UsageError
    from pilot_models.config import pilot_sets

    names = [s.strip() for s in text.split(",")]
    if not names or any(not s for s in names):
        raise UsageError(f"--subjects {text!r}: give pilot sets separated by commas, e.g. "
                         "FB,LFF,RLFF,RLFF")
    if len(names) > MAX_SUBJECTS:
        raise UsageError(f"--subjects: {len(names)} subjects; at most {MAX_SUBJECTS}")
    known = pilot_sets(cfg)
    for s in names:
        if s not in known:
            raise UsageError(f"--subjects: {s!r} is not one of {', '.join(known)} "
                             "(pilot.sets of the config)")
    return names


# ----------------------------------------------------------------------------- progress


class Bar:
    """One line on stderr, rewritten per run on a terminal (elsewhere one line per subject):
    a bar over the runs flown and those still expected (training's length is only known
    once the plateau is reached, so the total is an estimate until the last subject)."""

    def __init__(self, subjects: int, per_subject: int) -> None:
        self.tty = sys.stderr.isatty()
        self.subjects = subjects
        self.expect = per_subject  # runs a subject not started yet is expected to take
        self.done = 0

    def show(self, left_now: int, left_after: int, text: str, end: bool = False) -> None:
        total = max(self.done + left_now + left_after * self.expect, 1)
        if not self.tty and not end:
            return
        width = 30
        n = int(width * self.done / total)
        line = f"  [{'#' * n}{'.' * (width - n)}] {self.done}/{total} runs  {text}"
        sys.stderr.write(("\r" + line.ljust(96)) if self.tty else line + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ----------------------------------------------------------------------------- the study


def _expected_runs(protocol) -> tuple[int, int]:
    tr = protocol.training
    train = tr.runs if tr.rule == "fixed" else max(tr.runs, tr.window)
    return train, protocol.measurement.runs * len(protocol.conditions)


def _check_fresh(data: Path, ids: list[str]) -> None:
    """A subject of this study that already has a finished (or aborted) session is not
    simulated again on top of it (its runs would be pooled with the new ones)."""
    from app.errors import UsageError
    from sessions.session import read_sidecar

    for sid in ids:
        for ses in sorted((data / f"sub-{sid}").glob("ses-*")):
            status = (read_sidecar(ses) or {}).get("status")
            if status in ("finished", "aborted"):
                raise UsageError(f"{ses}: a {status} session of {sid} is already there; "
                                 "simulate the study into a new --data folder")


def simulate_subject(data: Path, sid: str, set_name: str, index: int, protocol, cfg,
                     args, bar: Bar) -> dict:
    """One subject's session, flown to its end; its summary."""
    from app.runs import RunSpec, fly
    from sessions.session import SessionRunner

    runner = SessionRunner(data, sid, protocol=subject_protocol(protocol, set_name),
                           protocol_file=args.protocol, config=cfg,
                           seed_base=seed_base(args.seed, index))
    n_meas = runner.protocol.measurement.runs * len(runner.protocol.conditions)
    tr = runner.protocol.training
    first = len(runner.runs)

    def left() -> int:
        train = len(runner.counted("training"))
        meas = len(runner.counted("measurement"))
        if runner.status == "training":
            want = tr.runs if tr.rule == "fixed" else max(tr.runs, tr.window)
            return max(want - train, 1) + n_meas
        return max(n_meas - meas, 0)

    def fly_plan(plan, path):
        if plan.kind == "training":
            n = len(runner.counted("training")) + 1
            run_cfg, pilot, record = training_stage(plan.config, set_name, n)
            what = f"training run {n} (p = {record['progress']:.2f})"
        else:
            run_cfg, pilot, record = final_stage(plan.config, set_name)
            what = f"measurement {len(runner.counted('measurement')) + 1}/{n_meas}"
        bar.show(left(), bar.subjects - index - 1, f"{sid} {set_name}: {what}")
        spec = RunSpec(run_cfg, input="model", pilot=pilot, remnant=True, seed=plan.seed,
                       record=str(plan.path),
                       meta={**plan.meta, "input": "model", "pilot": pilot, "simulated": record})
        outcome = fly(spec)
        bar.done += 1
        return outcome

    runner.run_session(fly_plan)
    _write_curve(runner)
    train = runner.counted("training")
    meas = runner.counted("measurement")
    plateau = runner.state.get("plateau") or {}
    rms = [r["rms_ey_m"] for r in meas if r.get("rms_ey_m") is not None]
    mx = [r["max_ey_m"] for r in meas if r.get("max_ey_m") is not None]
    return {
        "subject": sid, "set": set_name, "session_dir": str(runner.dir),
        "status": runner.status, "runs_flown_now": len(runner.runs) - first,
        "training_runs": len(train), "measurement_runs": len(meas),
        "plateau": {k: plateau.get(k) for k in ("reached", "spread", "mean_rms_ey_m",
                                                 "at_run")} if plateau else None,
        "training_rms_ey_m": [r["rms_ey_m"] for r in train],
        "mean_rms_ey_m": sum(rms) / len(rms) if rms else None,
        "best_max_ey_m": min(mx) if mx else None,
        "seed_base": runner.seed_base,
    }


def _write_curve(runner) -> None:
    """The session folder's learning curve, as the lab leaves it."""
    from sessions.summary import CURVE_PNG, session_rows, write_learning_curve

    rows, _ = session_rows(runner.dir)
    write_learning_curve(rows, runner.dir / CURVE_PNG,
                         title=f"sub-{runner.subject} ses-{runner.session:02d} (simulated)")


def main(args: argparse.Namespace) -> int:
    from app.commands.common import config_from_args, print_json
    from app.errors import UsageError
    from sessions.session import Protocol, load_protocol

    cfg = config_from_args(args)
    sets = parse_subjects(args.subjects, cfg)
    if not 0 <= args.seed <= 1_000_000:
        raise UsageError(f"--seed {args.seed}: must be within 0..1000000")
    protocol = load_protocol(args.protocol, cfg) if args.protocol else Protocol()
    from sessions.outputs import check_folder

    data = check_folder(args.data, "data folder")
    ids = [f"S{i + 1:02d}" for i in range(len(sets))]
    _check_fresh(data, ids)
    train, meas = _expected_runs(protocol)
    tr = protocol.training
    rule = (f"a fixed {tr.runs} training runs" if tr.rule == "fixed" else
            f"training until the last {tr.window} RMS(e_y) lie within {tr.tolerance:.0%} of "
            f"their mean (at least {tr.runs}, at most {tr.max_runs})")
    print(f"simulating {len(sets)} subject(s) into {data}: {rule}, then {meas} measurement "
          f"runs; seed {args.seed}", file=sys.stderr)
    bar = Bar(len(sets), train + meas)
    t0 = time.perf_counter()
    results = []
    try:
        for i, (sid, name) in enumerate(zip(ids, sets)):
            res = simulate_subject(data, sid, name, i, protocol, cfg, args, bar)
            bar.expect = res["training_runs"] + meas
            results.append(res)
            bar.show(0, len(sets) - i - 1, f"{sid} {name}: {res['training_runs']} training, "
                     f"{res['measurement_runs']} measurement runs", end=True)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    if args.json:
        print_json({"data": str(data), "subjects": results, "wall_s": wall})
        return 0
    for r in results:
        pl = r["plateau"] or {}
        how = ""
        if pl:
            spread = (f": spread {pl['spread']:.1%} of their mean {pl['mean_rms_ey_m']:.3f} m"
                      if pl.get("spread") is not None and pl.get("mean_rms_ey_m") else "")
            how = (f" (plateau reached{spread})" if pl.get("reached") else
                   f" (no plateau by max_runs{spread}; training ended there)")
        best = f"{r['best_max_ey_m']:.3f} m" if r["best_max_ey_m"] is not None else "-"
        mean = f"{r['mean_rms_ey_m']:.3f} m" if r["mean_rms_ey_m"] is not None else "-"
        print(f"{r['subject']} {r['set']}: {r['training_runs']} training runs{how}, "
              f"{r['measurement_runs']} measurement runs, mean RMS(e_y) {mean}, best "
              f"max|e_y| {best}; {r['session_dir']}")
    n = sum(r["runs_flown_now"] for r in results)
    print(f"{n} runs flown in {wall:.1f} s; next: lrsim analyze {data} --out OUT")
    return 0
