"""Export a run file to CSV, MATLAB .mat or NumPy .npz, for tools that do not read msgpack.

Every format carries the channels (one column / variable / array each, SI units) and the
metadata (units, run, config, footer, the reader's notes) so an exported file stands alone.
Torn files export what they hold; the caller warns.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from plant.errors import UsageError
from plant.registry import Registry

if TYPE_CHECKING:
    from sessions.runfile import RunData

# numpy and scipy are imported inside the writers: the command line reads FORMATS to list
# its choices and must answer --help fast.



def metadata(data: RunData) -> dict:
    """What an export says about its run, as plain JSON-able values."""
    return {
        "source_file": data.path,
        "format": data.header.get("format"),
        "version": data.header.get("version"),
        "rate_hz": data.rate_hz,
        "ticks": data.n_ticks,
        "complete": data.complete,
        "units": data.units,
        "created": data.header.get("created"),
        "run": data.run,
        "software": data.header.get("software"),
        "config": data.header.get("config"),
        "footer": data.footer,
        "events": [dict(e) for e in data.events],
        "notes": list(data.notes),
    }


def _json(obj) -> str:
    return json.dumps(obj, default=str, allow_nan=True, separators=(",", ":"))


def write_csv_table(
    f: io.TextIOBase, names: list[str], units: list[str], columns: list,
    comments: list[str] = (),
) -> None:
    """lrsim's CSV layout (run exports, reproduced figures): ``# `` comment lines, then
    ``# units: u1,u2,...``, the column names, and one row per sample in %.17g (17 digits:
    float64 round-trips). Readers skip the ``#`` lines; the names line is the first other."""
    for line in comments:
        f.write(f"# {line}\n")
    f.write("# units: " + ",".join(units) + "\n")
    f.write(",".join(names) + "\n")
    if columns and len(columns[0]):
        import numpy as np

        np.savetxt(f, np.column_stack(columns), fmt="%.17g", delimiter=",")


def csv_json(obj) -> str:
    """A value on one comment line of a CSV header (compact JSON)."""
    return _json(obj)


def to_csv(data: RunData, f: io.TextIOBase) -> None:
    meta = metadata(data)
    names = list(data.channels)
    comments = [
        f"lrsim run export of {data.path}",
        f"complete: {str(data.complete).lower()}; ticks: {data.n_ticks}; "
        f"rate_hz: {data.rate_hz:g}",
        *(f"note: {note}" for note in data.notes),
        f"run: {_json(meta['run'])}",
        f"footer: {_json(meta['footer'])}",
        f"config: {_json(meta['config'])}",
    ]
    columns = [data.channels[n] for n in names] if data.n_ticks else []
    write_csv_table(f, names, [data.units.get(n, "") for n in names], columns, comments)


def _mat_safe(obj):
    """scipy.io.savemat takes no None and no lists of mixed things: text them."""
    if obj is None:
        return ""
    if isinstance(obj, dict):
        return {str(k): _mat_safe(v) for k, v in obj.items()}
    if isinstance(obj, bool):
        return obj
    if isinstance(obj, (int, float, str)):
        return obj
    return _json(obj)


def to_mat(data: RunData, f) -> None:
    import numpy as np
    import scipy.io

    meta = metadata(data)
    mdict: dict = {name: np.asarray(arr).reshape(-1, 1) for name, arr in data.channels.items()}
    m = {
        "source_file": meta["source_file"],
        "rate_hz": meta["rate_hz"],
        "ticks": meta["ticks"],
        "complete": meta["complete"],
        "units": meta["units"],
        "created": meta["created"] or "",
        "run": _mat_safe(meta["run"]),
        "notes": "\n".join(meta["notes"]),
        "header_json": _json({k: v for k, v in data.header.items()}),
        "footer_json": _json(meta["footer"]),
        "events_json": _json(meta["events"]),
    }
    if "meta" in mdict:  # pragma: no cover - no channel is called meta
        raise UsageError("a channel named 'meta' clashes with the metadata struct")
    mdict["meta"] = m
    scipy.io.savemat(f, mdict, do_compression=True, oned_as="column")


def to_npz(data: RunData, f) -> None:
    import numpy as np

    arrays = {name: np.asarray(arr) for name, arr in data.channels.items()}
    arrays["metadata"] = np.array(_json(metadata(data)))
    np.savez_compressed(f, **arrays)


def export(data: RunData, fmt: str, out: str | Path, *, force: bool = False) -> Path:
    """Write ``data`` as ``fmt`` to ``out``: to a temporary file next to it, then renamed,
    so a failed export never leaves half a file. The rule of ``sessions.outputs``: an
    existing file only with ``force``, and never the run it exports nor any run file,
    ``force`` or not."""
    from sessions.outputs import Outputs

    if fmt not in FORMATS:
        raise UsageError(f"--to {fmt}: must be one of {', '.join(FORMATS.names())}")
    out = Path(out)
    if out.suffix.lower() == ".lrrun":
        raise UsageError(f"{out}: an export is not a run file; name it "
                         f"{out.with_suffix(FORMATS.get(fmt).suffix).name} or the like")
    rule = Outputs(None, force=force, inputs=[data.path] if data.path else [])
    with rule.file(out) as tmp:
        FORMATS.get(fmt).write(data, tmp)
    return out


@dataclass(frozen=True)
class ExportFormat:
    """One export format: ``write(data, path)`` writes the whole file at ``path``."""

    write: Callable[[RunData, Path], None]
    suffix: str
    description: str


def _write_csv(data: RunData, path: Path) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        to_csv(data, f)


def _binary(fn: Callable[[RunData, object], None]) -> Callable[[RunData, Path], None]:
    def write(data: RunData, path: Path) -> None:
        with open(path, "wb") as f:
            fn(data, f)

    return write


#: The export formats (``lrsim export --to``): one entry each.
FORMATS: Registry[ExportFormat] = Registry("export format")
FORMATS.register("csv", ExportFormat(_write_csv, ".csv", "comma-separated text, # metadata lines"))
FORMATS.register("mat", ExportFormat(_binary(to_mat), ".mat", "MATLAB v5, one column per channel"))
FORMATS.register("npz", ExportFormat(_binary(to_npz), ".npz", "NumPy, one array per channel"))
