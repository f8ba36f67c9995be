"""Subjects, sessions and the protocol: which run comes next, and where its file goes.

    DATA/sub-<ID>/ses-<NN>/sub-<ID>_ses-<NN>_run-<NNN>.lrrun   + session.yaml beside them

The subject ID is pseudonymous (a short code, never a name). ``session.yaml`` is rewritten
atomically after every run (temp file, fsync, rename), and the run files themselves are the
truth: after a crash the runner finds the run file that has no outcome in the sidecar, counts
it as aborted (a torn run is kept, never overwritten) and resumes at the next run number.

The runner takes ``fly(plan, record_path) -> Outcome``: the lab's window, or in tests the
headless loop with a model pilot. Operator actions (repeat, abort, confirm the plateau) are
methods; the keys that call them belong to the display.
"""

from __future__ import annotations

import datetime
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from plant.errors import ConfigError, UsageError
from sessions.config import Config, to_dict
from sessions.files import write_atomic
from sessions.runfile import EXTENSION, RunFileError, read_run, utc_now

SUBJECT_RE = re.compile(r"[A-Za-z0-9]{1,16}")
RUN_RE = re.compile(r"sub-([A-Za-z0-9]{1,16})_ses-(\d{2,})_run-(\d{3,})" + re.escape(EXTENSION))
SIDECAR = "session.yaml"


#: The stick calibration's numbers (session.yaml ``stick_calibration``, config ``input.*``).
CALIBRATION_KEYS = ("axis_min", "axis_centre", "axis_max")


def check_subject(subject: str) -> str:
    """A pseudonymous subject code: 1-16 letters or digits (e.g. S07, P3A). Names, spaces
    and punctuation are refused so that no identity ends up in file names."""
    if not isinstance(subject, str) or not SUBJECT_RE.fullmatch(subject):
        raise UsageError(
            f"subject {subject!r}: use a pseudonymous code of 1-16 letters or digits "
            "(e.g. S07), never a name"
        )
    return subject


# ----------------------------------------------------------------------------- protocol


def _inputs() -> tuple[str, ...]:
    from sessions.sources import live_inputs

    return live_inputs()


def _scenes() -> tuple[str, ...]:
    from scenes import SCENES

    return SCENES.names()


@dataclass(frozen=True)
class Condition:
    name: str = "joystick"
    input: str = field(default="joystick", metadata={"choices": _inputs})
    # a set of the config's pilot.sets: checked against the session's config
    pilot: str = "RLFF"
    disturbance_gain: float = field(default=4.0, metadata={"min": 0.0, "max": 90.0})
    scene: str = field(default="outside", metadata={"choices": _scenes})


#: Runs of one kind in a session at most: 10^20 is a typo that overflowed the run numbers and
#: the preflight's disk estimate. The bound is far above any session (the paper's had 10
#: measurement runs a condition) so that the preflight can still be asked about a huge one.
MAX_RUNS = 10**7


@dataclass(frozen=True)
class Training:
    rule: str = field(default="plateau", metadata={"choices": ("plateau", "fixed")})
    runs: int = field(default=5, metadata={"min": 0, "max": MAX_RUNS})  # fixed: this many;
    # plateau: at least this many
    window: int = field(default=5, metadata={"min": 2, "max": MAX_RUNS})  # plateau: last N ...
    tolerance: float = field(default=0.1, metadata={"min": 0.0, "max": 1.0, "lo_open": True})
    max_runs: int = field(default=40, metadata={"min": 1, "max": MAX_RUNS})  # then the
    # experimenter decides
    condition: str = ""  # default: the first condition


@dataclass(frozen=True)
class Measurement:
    runs: int = field(default=10, metadata={"min": 1, "max": MAX_RUNS})  # per condition


@dataclass(frozen=True)
class Protocol:
    """A session's procedure: train until the plateau (or a fixed count), then measure."""

    name: str = "lateral-reposition"
    conditions: tuple[Condition, ...] = (Condition(),)
    training: Training = field(default_factory=Training)
    measurement: Measurement = field(default_factory=Measurement)
    repeat_invalid: bool = False  # a run whose timing verdict is invalid does not count

    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def training_condition(self) -> Condition:
        return self.condition(self.training.condition) if self.training.condition else \
            self.conditions[0]


def _protocol_from_loc(loc: Any, config: Config | None = None) -> Protocol:
    # The config machinery (file:line errors, unknown keys, ranges, choices) applied to the
    # protocol's own dataclasses.
    from sessions.config import build_dataclass as _build
    from sessions.config import where as _where

    proto: Protocol = _build(Protocol, loc, "")
    top = loc.value
    where = _where(top["conditions"]) if "conditions" in top else _where(loc)
    names = [c.name for c in proto.conditions]
    if not names:
        raise ConfigError(f"{where}: conditions: at least one condition is needed")
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ConfigError(f"{where}: conditions: duplicate name {sorted(dup)[0]!r}")
    tr = proto.training
    if tr.condition and tr.condition not in names:
        w = _where(top["training"].value.get("condition", top["training"]))
        raise ConfigError(
            f"{w}: training.condition: {tr.condition!r} is not one of {', '.join(names)}"
        )
    if tr.rule == "plateau" and tr.max_runs < max(tr.runs, tr.window):
        w = _where(top["training"]) if "training" in top else _where(loc)
        raise ConfigError(f"{w}: training.max_runs must be >= runs and window")
    sets = tuple((config or Config()).pilot.sets)
    for i, c in enumerate(proto.conditions):
        if c.pilot not in sets:
            node = top["conditions"].value[i]
            w = _where(node.value.get("pilot", node) if isinstance(node.value, dict) else node)
            raise ConfigError(f"{w}: conditions[{i}].pilot: {c.pilot!r} is not one of "
                              f"{', '.join(sets)} (pilot.sets of the config)")
    return proto


def load_protocol(path: str | Path | None = None, config: Config | None = None) -> Protocol:
    """The protocol YAML at ``path`` (defaults for anything it leaves out), validated with
    file:line errors (a condition's pilot against ``config``'s pilot sets); None gives the
    default protocol."""
    from sessions.config import read_located

    if path is None:
        return Protocol()
    return _protocol_from_loc(read_located(path, "protocol"), config)


def protocol_from_dict(tree: dict, file: str = "session.yaml protocol",
                       config: Config | None = None) -> Protocol:
    from sessions.config import locate as _locate

    return _protocol_from_loc(_locate(tree, file), config)


# ----------------------------------------------------------------------------- sidecar


def read_sidecar(path: str | Path) -> dict | None:
    """A session's ``session.yaml`` (a folder or the file itself): the mapping it holds, or
    None when there is none; an unreadable file, bad YAML or anything but a mapping is a
    one-line ``UsageError`` naming the file. The one reader of sidecars."""
    p = Path(path)
    if p.is_dir():
        p = p / SIDECAR
    if not p.exists():
        return None
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"{p}: cannot read: {first}") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise UsageError(f"{p}: not an lrsim session file (expected a mapping, got "
                         f"{_kind(doc)})")
    problem = check_sidecar(doc)
    if problem:
        where, msg = problem
        raise UsageError(f"{p}:{_line_of(p, where)}: {_dotted(where)}: {msg}")
    return doc


#: The session.yaml versions this lrsim reads (docs/FORMAT.md, Session folders).
SIDECAR_VERSIONS = (1,)


def _kind(v: Any) -> str:
    if v is None:
        return "nothing"
    return {bool: "true/false", int: "a whole number", float: "a number", str: "text",
            list: "a list", dict: "a mapping"}.get(type(v), type(v).__name__)


def _want(types: tuple) -> str:
    names = {bool: "true/false", int: "a whole number", float: "a number", str: "text",
             list: "a list", dict: "a mapping", type(None): "nothing"}
    return " or ".join(dict.fromkeys(names[t] for t in types if t in names))


def _is(v: Any, *types: type) -> bool:
    if isinstance(v, bool):
        return bool in types
    if float in types and isinstance(v, int):
        return True
    return isinstance(v, types)


_TEXT = (str, type(None))
_TIME = (str, type(None), datetime.datetime, datetime.date)
_NUM = (float, type(None))
#: The keys session.yaml holds, and what each may be (unknown keys are left alone: the
#: format grows by adding).
_TOP: dict[str, tuple] = {
    "format": (str,), "version": (int,), "subject": (str, int), "session": (int,),
    "protocol": (dict,), "protocol_file": _TEXT, "created": _TIME, "updated": _TIME,
    "status": (str,), "plateau": (dict, type(None)), "runs": (list,), "seed_base": (int,),
}
_RUN: dict[str, tuple] = {
    "run": (int,), "file": (str,), "kind": (str,), "condition": _TEXT, "started": _TIME,
    "ended": _TIME, "complete": (bool,), "reason": _TEXT, "ticks": (int,), "rms_ey_m": _NUM,
    "max_ey_m": _NUM, "verdict": _TEXT, "excluded": (bool,), "note": _TEXT,
    "recovered": (bool,), "timing": (dict, type(None)),
}


def check_sidecar(doc: dict) -> tuple[list, str] | None:
    """What is wrong with a session.yaml mapping, as (key path, message), or None: its
    format and version, and the type of every key lrsim reads (a hand-edited file must not
    make a reader crash or misread it)."""
    from sessions.runfile import SEED_MAX

    if "format" in doc and doc["format"] != "lrsim-session":
        return ["format"], f"{doc['format']!r} is not 'lrsim-session'"
    if "version" in doc and (not _is(doc["version"], int)
                             or doc["version"] not in SIDECAR_VERSIONS):
        return ["version"], (f"{doc['version']!r} is not understood (this lrsim "
                             f"reads version {', '.join(map(str, SIDECAR_VERSIONS))})")
    for key, types in _TOP.items():
        if key in doc and not _is(doc[key], *types):
            return [key], f"expected {_want(types)}, got {_kind(doc[key])} {doc[key]!r}"[:200]
    if "seed_base" in doc and not 0 <= doc["seed_base"] <= SEED_MAX - 10**6:
        return ["seed_base"], f"{doc['seed_base']} is not within 0..{SEED_MAX - 10**6}"
    for i, entry in enumerate(doc.get("runs") or []):
        if not isinstance(entry, dict):
            return ["runs", i], f"expected a mapping (one run), got {_kind(entry)} {entry!r}"
        for key, types in _RUN.items():
            if key in entry and not _is(entry[key], *types):
                return ["runs", i, key], (f"expected {_want(types)}, got "
                                          f"{_kind(entry[key])} {entry[key]!r}"[:200])
        for key in ("run", "ticks"):
            if key in entry and entry[key] < 0:
                return ["runs", i, key], f"{entry[key]} is negative"
    return None


def _dotted(path: list) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if j else k)
                   for j, k in enumerate(path))


def _line_of(p: Path, path: list) -> int:
    """The line of the value at ``path`` in the YAML file (1 if it cannot be told)."""
    try:
        node = yaml.compose(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return 1
    for key in path:
        if isinstance(node, yaml.MappingNode):
            nxt = next((v for k, v in node.value if getattr(k, "value", None) == str(key)),
                       None)
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) \
                and key < len(node.value):
            nxt = node.value[key]
        else:
            nxt = None
        if nxt is None:
            break
        node = nxt
    return node.start_mark.line + 1 if node is not None else 1


def _num(v: Any) -> float | None:
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return None


@dataclass
class RunPlan:
    """What the next run is: its number, kind, condition, configuration, file and header
    metadata (pass ``meta`` to the Recorder)."""

    number: int
    kind: str  # training | measurement
    condition: Condition
    config: Config
    seed: int
    path: Path
    meta: dict
    plateau_pending: bool = False  # the plateau is reached: ask the experimenter to confirm


@dataclass
class PlateauStatus:
    reached: bool
    window: list[float]  # RMS(e_y) of the last N counted training runs
    mean: float
    spread: float  # max |rms - mean| / mean
    tolerance: float
    training_runs: int
    at_max: bool  # max_runs reached without a plateau


class SessionRunner:
    """Decides the next run of a subject's session and records each outcome.

    A run's seed is ``seed_base + session * 1000 + run``; ``seed_base`` is 0 for a lab
    session and, for a simulated study's subject (``lrsim simulate-study``), that subject's
    own, kept in ``session.yaml`` so that a resumed session goes on with the same seeds."""

    def __init__(
        self,
        data_dir: str | Path,
        subject: str,
        *,
        protocol: Protocol | None = None,
        protocol_file: str | None = None,
        session: int | None = None,
        config: Config | None = None,
        seed_base: int | None = None,
    ) -> None:
        self.subject = check_subject(subject)
        self.data_dir = Path(data_dir)
        self.base_config = config or Config()
        subj_dir = self.data_dir / f"sub-{subject}"
        if session is None:
            session = self._pick_session(subj_dir)
        if not 1 <= session <= 99:
            raise UsageError(f"session {session}: must be within 1..99")
        self.session = session
        self.dir = subj_dir / f"ses-{session:02d}"
        self.sidecar = self.dir / SIDECAR
        if self.sidecar.exists():
            self.state = self._load_sidecar()
            stored = protocol_from_dict(self.state["protocol"], f"{self.sidecar}: protocol",
                                        self.base_config)
            if protocol is not None and protocol != stored:
                raise UsageError(
                    f"{self.sidecar}: this session was started with another protocol; "
                    "resume it without --protocol or start a new session"
                )
            self.protocol = stored
            stored_base = self.seed_base
            if seed_base is not None and seed_base != stored_base:
                raise UsageError(
                    f"{self.sidecar}: this session's run seeds start at {stored_base}, not "
                    f"{seed_base}; resume it with the same seed or start a new session"
                )
        else:
            self.protocol = protocol or Protocol()
            self.state = {
                "format": "lrsim-session",
                "version": 1,
                "subject": subject,
                "session": session,
                "protocol_file": protocol_file,
                "protocol": to_dict(self.protocol),
                "created": utc_now(),
                "updated": utc_now(),
                "status": "training",
                "plateau": None,
                "runs": [],
            }
            if seed_base:  # a simulated study's subject: its own seeds (lab sessions: none)
                self.state["seed_base"] = int(seed_base)
        self.recovered = self._recover()
        self._save()

    @property
    def stick_calibration(self) -> dict | None:
        """The stick's calibration measured at this session's start (session.yaml
        ``stick_calibration``: axis_min, axis_centre, axis_max and the device), or None."""
        cal = self.state.get("stick_calibration")
        if not isinstance(cal, dict):
            return None
        if not all(isinstance(cal.get(k), (int, float)) and not isinstance(cal.get(k), bool)
                   for k in CALIBRATION_KEYS):
            raise UsageError(f"{self.sidecar}: stick_calibration needs numbers "
                             f"{', '.join(CALIBRATION_KEYS)}")
        return cal

    def set_stick_calibration(self, cal: dict) -> None:
        """Store the stick's calibration (the runs planned from now on apply it); the
        numbers are checked like the config's ``input.axis_*``."""
        self.base_config.replace(**{f"input.{k}": float(cal[k]) for k in CALIBRATION_KEYS})
        self.state["stick_calibration"] = {**cal, "measured": utc_now()}
        self._save()

    @property
    def seed_base(self) -> int:
        v = self.state.get("seed_base", 0)
        return v if isinstance(v, int) and not isinstance(v, bool) else 0

    # ------------------------------------------------------------------ files
    def _pick_session(self, subj_dir: Path) -> int:
        """The latest session if it is not finished (resume), else the next number."""
        nums = sorted(int(p.name[4:]) for p in subj_dir.glob("ses-*") if p.name[4:].isdigit())
        if not nums:
            return 1
        last = subj_dir / f"ses-{nums[-1]:02d}" / SIDECAR
        try:
            status = (read_sidecar(last) or {}).get("status")
        except UsageError:
            status = None
        return nums[-1] if status not in ("finished", "aborted") else nums[-1] + 1

    def _load_sidecar(self) -> dict:
        st = read_sidecar(self.sidecar)
        if st is None or st.get("format") != "lrsim-session":
            raise UsageError(f"{self.sidecar}: not an lrsim session file")
        if st.get("subject") != self.subject:
            raise UsageError(f"{self.sidecar}: belongs to subject {st.get('subject')!r}")
        st.setdefault("runs", [])
        return st

    def _save(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self.state["updated"] = utc_now()
        write_atomic(self.sidecar, yaml.safe_dump(self.state, sort_keys=False))

    def run_path(self, number: int) -> Path:
        return self.dir / f"sub-{self.subject}_ses-{self.session:02d}_run-{number:03d}{EXTENSION}"

    def _files(self) -> dict[int, Path]:
        out = {}
        for p in self.dir.glob(f"*{EXTENSION}"):
            m = RUN_RE.fullmatch(p.name)
            if m and m.group(1) == self.subject and int(m.group(2)) == self.session:
                out[int(m.group(3))] = p
        return out

    def _recover(self) -> list[int]:
        """Run files without an outcome in the sidecar (the program died during or right
        after them): add them from the file itself; a torn one counts as aborted."""
        known = {r["run"] for r in self.state["runs"]}
        added = []
        for num, path in sorted(self._files().items()):
            if num in known:
                continue
            entry = self._entry_from_file(num, path)
            self.state["runs"].append(entry)
            added.append(num)
        self.state["runs"].sort(key=lambda r: r["run"])
        return added

    def _entry_from_file(self, num: int, path: Path, kind: str | None = None,
                         condition: str | None = None) -> dict:
        try:
            d = read_run(path)
        except RunFileError as exc:
            return {"run": num, "file": path.name, "kind": kind or "unknown",
                    "condition": condition, "complete": False, "reason": f"unreadable: {exc}",
                    "ticks": 0, "rms_ey_m": None, "max_ey_m": None, "recovered": True}
        m = d.metrics()
        reason = d.footer.get("reason") if d.footer else "torn: no footer (the program died)"
        return {
            "run": num, "file": path.name,
            "kind": kind or d.run.get("kind", "unknown"),
            "condition": condition or d.run.get("condition"),
            "started": d.header.get("created"),
            "ended": d.footer.get("ended") if d.footer else None,
            "complete": d.complete, "reason": reason, "ticks": d.n_ticks,
            "rms_ey_m": _num(m["rms_ey_m"]), "max_ey_m": _num(m["max_ey_m"]),
            "verdict": ((d.footer or {}).get("timing") or {}).get("verdict"),
            "recovered": True,
        }

    # ------------------------------------------------------------------ decisions
    def counted(self, kind: str) -> list[dict]:
        """The complete, not excluded runs of a kind (training or measurement): the runs
        that count towards the plateau and the measurement total (with the protocol's
        ``repeat_invalid``, a run whose timing verdict is invalid does not count: the same
        kind of run comes again)."""
        repeat_invalid = self.protocol.repeat_invalid
        return [r for r in self.state["runs"] if r.get("kind") == kind and r.get("complete")
                and not r.get("excluded")
                and not (repeat_invalid and r.get("verdict") == "invalid")]

    def plateau(self) -> PlateauStatus:
        tr = self.protocol.training
        runs = self.counted("training")
        rms = [r["rms_ey_m"] for r in runs if _num(r.get("rms_ey_m")) is not None]
        win = rms[-tr.window:] if len(rms) >= tr.window else []
        mean = sum(win) / len(win) if win else math.nan
        spread = max(abs(v - mean) for v in win) / mean if win and mean > 0 else math.nan
        reached = bool(win) and len(runs) >= tr.runs and spread <= tr.tolerance
        return PlateauStatus(reached, win, mean, spread, tr.tolerance, len(runs),
                             len(runs) >= tr.max_runs)

    @property
    def status(self) -> str:
        return self.state["status"]

    def _training_done(self) -> bool:
        tr = self.protocol.training
        if tr.rule == "fixed":
            return len(self.counted("training")) >= tr.runs
        return bool(self.state.get("plateau") and self.state["plateau"].get("confirmed"))

    def _measurement_condition(self) -> Condition | None:
        done = self.counted("measurement")
        per = self.protocol.measurement.runs
        for c in self.protocol.conditions:
            if sum(1 for r in done if r.get("condition") == c.name) < per:
                return c
        return None

    def next_plan(self) -> RunPlan | None:
        """The next run, or None when the session is finished or aborted."""
        if self.status in ("finished", "aborted"):
            return None
        pending = False
        if self._training_done():
            cond = self._measurement_condition()
            if cond is None:
                self.state["status"] = "finished"
                self._save()
                return None
            kind = "measurement"
        else:
            kind, cond = "training", self.protocol.training_condition
            if self.protocol.training.rule == "plateau":
                st = self.plateau()
                pending = st.reached or st.at_max
        if self.state["status"] != kind:
            self.state["status"] = kind
            self._save()
        nums = [r["run"] for r in self.state["runs"]] + list(self._files())
        number = max(nums, default=0) + 1
        if number > 999:
            raise UsageError(f"{self.dir}: run numbers are exhausted (999)")
        cal = self.stick_calibration
        cfg = self.base_config.replace(**{
            "disturbance.gain": cond.disturbance_gain,
            "display.scene": cond.scene,
            "pilot.model": cond.pilot,
            # the stick as calibrated at this session's start: every run applies it, and
            # its header (the config) records it
            **({f"input.{k}": float(cal[k]) for k in CALIBRATION_KEYS} if cal else {}),
        })
        meta = {"subject": self.subject, "session": self.session, "run": number,
                "kind": kind, "condition": cond.name, "protocol": self.protocol.name}
        seed = self.seed_base + self.session * 1000 + number
        return RunPlan(number, kind, cond, cfg, seed=seed,
                       path=self.run_path(number), meta=meta, plateau_pending=pending)

    # ------------------------------------------------------------------ outcomes & actions
    def record(self, plan: RunPlan, outcome: Any | None, error: str | None = None) -> dict:
        """Store a run's outcome (or, with outcome None, what its file holds)."""
        if outcome is None:
            entry = self._entry_from_file(plan.number, plan.path, plan.kind, plan.condition.name)
            entry.pop("recovered", None)
            if error:
                entry["reason"] = error
        else:
            entry = {
                "run": plan.number, "file": plan.path.name, "kind": plan.kind,
                "condition": plan.condition.name,
                "started": None, "ended": utc_now(),
                "complete": bool(outcome.complete), "reason": outcome.reason,
                "ticks": int(outcome.ticks),
                "rms_ey_m": _num(outcome.metrics.get("rms_ey_m")),
                "max_ey_m": _num(outcome.metrics.get("max_ey_m")),
                "verdict": outcome.timing.get("verdict"),
            }
            if plan.path.exists():
                try:
                    entry["started"] = read_run(plan.path).header.get("created")
                except RunFileError:
                    pass
        self.state["runs"] = [r for r in self.state["runs"] if r["run"] != plan.number]
        self.state["runs"].append(entry)
        self.state["runs"].sort(key=lambda r: r["run"])
        self._save()
        return entry

    def fly_next(self, fly: Callable[[RunPlan, Path], Any]) -> tuple[RunPlan, dict] | None:
        """Plan the next run, fly it, record the outcome (also when ``fly`` raises: the run
        is recorded from its file, then the error goes on)."""
        plan = self.next_plan()
        if plan is None:
            return None
        try:
            outcome = fly(plan, plan.path)
        except BaseException as exc:
            self.record(plan, None, error=f"{type(exc).__name__}: {exc}")
            raise
        return plan, self.record(plan, outcome)

    def run_session(
        self,
        fly: Callable[[RunPlan, Path], Any],
        confirm_plateau: Callable[[PlateauStatus], bool] = lambda status: True,
        max_runs: int | None = None,
    ) -> list[dict]:
        """Fly runs until the session is finished; when the plateau is reached (or training
        hits max_runs) ``confirm_plateau`` is asked (the experimenter, in the lab)."""
        done = []
        while max_runs is None or len(done) < max_runs:
            plan = self.next_plan()
            if plan is None:
                break
            if plan.plateau_pending and confirm_plateau(self.plateau()):
                self.confirm_plateau()
                continue
            res = self.fly_next(fly)
            if res is None:
                break
            done.append(res[1])
        return done

    def confirm_plateau(self) -> None:
        """The experimenter agrees that training has plateaued: measurement runs follow."""
        st = self.plateau()
        self.state["plateau"] = {
            "confirmed": True, "at_run": max((r["run"] for r in self.state["runs"]), default=0),
            "window_rms_ey_m": st.window, "mean_rms_ey_m": _num(st.mean),
            "spread": _num(st.spread), "reached": st.reached, "time": utc_now(),
        }
        self._save()

    def repeat_last(self, reason: str = "repeated by the experimenter") -> dict | None:
        """Exclude the last run from the counts (its file stays): the next plan repeats its
        kind and condition under a new run number."""
        if not self.state["runs"]:
            return None
        last = self.state["runs"][-1]
        last["excluded"] = True
        last["note"] = reason
        self._save()
        return last

    def abort_session(self, reason: str = "aborted by the experimenter") -> None:
        self.state["status"] = "aborted"
        self.state["abort_reason"] = reason
        self._save()

    @property
    def runs(self) -> list[dict]:
        return [dict(r) for r in self.state["runs"]]

