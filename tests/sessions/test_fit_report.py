"""The analysis report's pilot-model fit section (sessions.report): doubtful numbers are
flagged (a parameter at its bound, a pool outside its runs), every warning is printed in
words and kept in pilot_fit.csv, and the 13-column table stays within an 1100 px window
(its last column was cut, in a scrolled box, by long values)."""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess

import pytest

from sessions import report as R

NAMES = R.FIT_COLUMNS


def _fit_row(value: float, se: float, **extra) -> dict:
    return {"converged": True, "method": "pem", "message": "converged", "vaf": 84.5,
            "params": dict.fromkeys(NAMES, value), "stderr": dict.fromkeys(NAMES, se),
            "at_bounds": [], "warnings": [], **extra}


def _res(value: float = 0.25, se: float = 0.05) -> dict:
    """Four subjects: S01's pool with omega_nms at its bound and K_t_phi outside its runs;
    S02 a failed pool with a long message; S03, S04 plain (long values, to widen it)."""
    s01 = _fit_row(value, se, at_bounds=["omega_nms"], outside_runs=["K_t_phi"], n_runs=2,
                   warnings=["omega_nms = 100 is at the bound of its search range",
                             "pooled K_t_phi = 0.580 lies outside its 2 runs' own estimates"])
    def runs() -> list[dict]:
        return [dict(_fit_row(value, se), file=f"run{i}.lrrun") for i in range(2)]

    s01_runs = runs()
    s01_runs[1]["warnings"] = ["run1.lrrun: the stick touches its stop for 0.29 % of the "
                               "window"]
    s02 = {"converged": False, "method": "pem", "n_runs": 2,
           "message": "no convergence within 200 evaluations of the criterion at the pair",
           "warnings": []}
    subs = {"S01": {"runs": s01_runs, "pooled": s01, "skipped": []},
            "S02": {"runs": runs(), "pooled": s02, "skipped": []}}
    for s in ("S03", "S04"):
        subs[s] = {"runs": runs(), "pooled": dict(_fit_row(value, se), n_runs=2),
                   "skipped": []}
    # S03: its pool's K_t_y on a ridge with the delays; two of its runs' own warnings
    subs["S03"]["pooled"]["warnings"] = ["K_t_y trades against the delays along a flat "
                                         "valley of the criterion: ..."]
    subs["S03"]["runs"][0]["warnings"] = ["K_t_phi trades against the delays ...",
                                          "zeta_nms = 4.999 is within one standard error"]
    return {"pilot_fit": {"method": "pem", "workers": 2, "seconds": 3.0, "fits": 12,
                          "conditions": [{"condition": None, "subjects": subs}]}}


def test_flagged_cells_and_the_warnings_in_words():
    html = "".join(R._pilot_fit_html(_res(), None, "", {}))
    assert '<table class="fit">' in html and "overflow-x" not in html
    row = html[html.index('<td class="l">S01</td>'):]
    row = row[: row.index("</tr>")]
    cells = re.findall(r"<td([^>]*)>([^<]*)</td>", row)
    flagged = {NAMES[i - 4] for i, (attr, _) in enumerate(cells)
               if re.search(r'class="[^"]*\bwarn\b', attr)}
    assert flagged == {"omega_nms", "K_t_phi"}
    attr = dict(zip(NAMES, (a for a, _ in cells[4:])))
    assert 'title="omega_nms: at (or within a standard error of) the bound' in attr["omega_nms"]
    assert "outside its runs&#x27; own estimates" in attr["K_t_phi"]
    assert [t for _, t in cells[4:]] == ["0.250 ± 0.050"] * len(NAMES)  # the text as before
    # every warning, pooled and per run, in words
    assert "4 warning(s) on these fits" in html
    assert "S03: 2 more on its runs' own fits (ridges, bounds: pilot_fit.csv)" in html
    row3 = html[html.index('<td class="l">S03</td>'):]
    row3 = row3[: row3.index("</tr>")]
    cells3 = re.findall(r"<td([^>]*)>([^<]*)</td>", row3)[4:]
    assert [k for k, (a, _) in zip(NAMES, cells3) if "warn" in a] == ["K_t_y"]
    assert "trades against the delays" in cells3[0][0]
    for w in ("S01, pooled: omega_nms = 100 is at the bound",
              "S01: run1.lrrun: the stick touches its stop for 0.29 %"):
        assert w in html.replace("&#x27;", "'")


def test_pilot_fit_csv_keeps_the_warnings(tmp_path):
    R._pilot_fit_csv(_res(), tmp_path)
    with (tmp_path / "pilot_fit.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    pooled = [r for r in rows if r["subject"] == "S01" and r["fit"] == "pooled"][0]
    assert pooled["warnings"].split(" | ") == _res()["pilot_fit"]["conditions"][0][
        "subjects"]["S01"]["pooled"]["warnings"]
    run1 = [r for r in rows if r["subject"] == "S01" and r["fit"] == "run1.lrrun"][0]
    assert "touches its stop" in run1["warnings"]


@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs headless chromium")
def test_the_table_fits_an_1100_px_window(tmp_path):
    """Laid out by Chromium at 1100 px wide with long values (-10.123 ± 12.345 in every
    cell): the table's right edge stays within the page's content box and the window."""
    res = _res(-10.123, 12.345)
    body = "".join(R._pilot_fit_html(res, None, "", {}))
    probe = ("<script>const t=document.querySelector('#pilot_fit_table table');"
             "const b=document.body;const cs=getComputedStyle(b);"
             "document.body.setAttribute('data-probe',JSON.stringify({table:"
             "t.getBoundingClientRect().right,content:b.getBoundingClientRect().right-"
             "parseFloat(cs.paddingRight),width:innerWidth}));</script>")
    page = tmp_path / "fit.html"
    page.write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'><style>{R._STYLE}"
                    f"</style></head><body>{body}{probe}</body></html>", encoding="utf-8")
    out = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu",
                          "--window-size=1100,2000", "--dump-dom", page.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    m = re.search(r"data-probe=\"([^\"]*)\"", out)
    assert m, out[-500:]
    got = json.loads(m.group(1).replace("&quot;", '"'))
    assert got["width"] == 1100
    assert got["table"] <= got["content"] + 0.5 <= got["width"], got


def test_the_feedforward_figure_marks_flagged_estimates():
    """S01's pooled K_t_phi is outside its runs and S03's K_t_y on a ridge (flagged): drawn
    hollow with a "!"; the other estimates filled, no mark."""
    from sessions.fitting import feedforward_figure, flagged

    subs = _res()["pilot_fit"]["conditions"][0]["subjects"]
    assert flagged(subs["S01"]["pooled"], "K_t_phi")
    assert not flagged(subs["S01"]["pooled"], "K_t_y")
    assert flagged({"warnings": ["K_t_y trades against the delays ..."]}, "K_t_y")
    fig = feedforward_figure(subs)
    ax_y, ax_phi = fig.get_axes()
    for ax, marked in ((ax_y, [1]), (ax_phi, [0])):  # pools drawn: S01, S03, S04
        pooled = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
        hollow = [i for i, ln in enumerate(pooled) if ln.get_markerfacecolor() == "none"]
        assert hollow == marked
        assert [t.get_text() for t in ax.texts if t.get_text() == "!"] == ["!"] * len(marked)
