"""A 40-run study fitted as ``lrsim analyze`` will fit it: four subjects' session folders
of 10 measurement runs each (model pilots with remnant: subject S1 flies FB, S2 RFF, S3 LFF,
S4 RLFF, seeds 0-9), recorded by the loop, then every run and each subject's pool fitted
(``sessions.fitting.fit_subjects``, 2 worker processes) and the feedforward figure drawn.

    python scripts/fit_study.py DIR [--runs 10] [--workers 2] [--figure F.png]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

MODELS = ("FB", "RFF", "LFF", "RLFF")


def record(root: Path, runs: int) -> list[Path]:
    import yaml

    from app.clock import SimClock
    from app.config import load_config
    from app.loop import run
    from pilot_models.model_pilot import ModelPilot
    from sessions.recorder import Recorder

    cfg = load_config()
    folders = []
    for i, model in enumerate(MODELS, 1):
        d = root / f"sub-S{i}" / "ses-01"
        folders.append(d)
        if (d / "session.yaml").exists():
            continue
        d.mkdir(parents=True, exist_ok=True)
        entries = []
        for k in range(runs):
            name = f"sub-S{i}_ses-01_run-{k + 1:03d}.lrrun"
            run(cfg, SimClock(cfg.timing.rate_hz), ModelPilot(cfg, model=model),
                [Recorder(d / name, None)], seed=k)
            entries.append({"run": k + 1, "file": name, "kind": "measurement"})
        (d / "session.yaml").write_text(yaml.safe_dump({"subject": f"S{i}", "runs": entries}))
    return folders


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dir")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--figure", default=None)
    a = p.parse_args(argv)
    folders = record(Path(a.dir), a.runs)
    from sessions.fitting import feedforward_figure, fit_subjects

    t0 = time.perf_counter()
    res = fit_subjects(folders, workers=a.workers)
    wall = time.perf_counter() - t0
    for s in res:
        pp = s["pooled"]["params"]
        se = s["pooled"]["stderr"]
        print(f"{s['subject']}: {len(s['runs'])} runs, pooled K_t_y {pp['K_t_y']:.3f} ± "
              f"{se['K_t_y']:.3f}, K_t_phi {pp['K_t_phi']:.3f} ± {se['K_t_phi']:.3f}, "
              f"{s['seconds']:.1f} s")
    print(f"{sum(len(s['runs']) for s in res)} runs and {len(res)} pools fitted in "
          f"{wall:.1f} s wall ({a.workers} workers)")
    if a.figure:
        feedforward_figure(res).savefig(a.figure, dpi=110)
    print(json.dumps({"wall_s": wall, "workers": a.workers,
                      "subjects": [{"subject": s["subject"], "seconds": s["seconds"]}
                                   for s in res]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
