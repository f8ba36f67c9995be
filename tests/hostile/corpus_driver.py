"""Runs lrsim's command line on a list of argument vectors in one process and prints one
JSON list of their outcomes: exit status, stdout, stderr, seconds, and the traceback of
anything that escaped ``app.cli.main`` (which the real program would have printed).

    python corpus_driver.py JOBS.json     (JOBS: a list of argument lists)

The test runs it in a subprocess under an address-space cap and a time limit, so a reader
that allocates without bound or hangs fails the test instead of the machine.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import time
import traceback


def main() -> int:
    jobs = json.loads(open(sys.argv[1], encoding="utf-8").read())
    from app.cli import main as cli

    out = []
    real = sys.stdout
    for argv in jobs:
        o, e = io.StringIO(), io.StringIO()
        tb = None
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            try:
                rc = cli(argv)
            except SystemExit as exc:
                rc = exc.code if isinstance(exc.code, int) else 2
            except BaseException:  # noqa: BLE001 - what the real program would print
                rc = 1
                tb = traceback.format_exc()
        out.append({"argv": argv, "rc": rc, "stdout": o.getvalue(), "stderr": e.getvalue(),
                    "seconds": time.perf_counter() - t0, "traceback": tb})
    real.write(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
