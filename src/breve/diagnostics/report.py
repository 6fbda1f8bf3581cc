"""A run's report: header, scorecard, ripple evidence and figures, as Markdown and one HTML page.

:func:`write_report` reads a run directory (complete, diverged, failed or incomplete), diagnoses it
(:func:`breve.diagnostics.diagnose`), draws the figures of :mod:`breve.diagnostics.figures` and
writes::

    <out_dir>/                 default <run_dir>/report/
      report.html              one page, inline CSS; the figures embedded (see below)
      report.md                the same content in Markdown, figures linked relatively
      figures/<name>.png       one PNG per figure (deterministic names, figures.FILE_NAMES)

Header: the badge and the subtitle give the run's status and its scorecard's verdict
(``complete · FAIL``; a failing scorecard's badge is red and a banner names the gated rows that did
not pass, in both pages, so a failing run never looks green), and the damping law as the spec
names it (``controller.damping implicit``, ``explicit_substeps (substeps 20)``), the registered
step behind it (``imex_euler``) only as a detail of its row.

HTML figures: with ``embed=True`` (the default) each ``<img>`` carries its PNG as a base64
``data:`` URI, so ``report.html`` alone is the whole report (it can be mailed or archived on its
own); each image is also wrapped in a link to ``figures/<name>.png`` for the full-size file. With
``embed=False`` the ``<img src>`` is the relative link ``figures/<name>.png`` (a lighter page that
needs the folder beside it). Either way every image names its file in a ``data-figure`` attribute,
and a tiny inline script sets ``<body data-images-loaded="<loaded>/<total>">`` after the page's
``load`` event (an image counts as loaded when ``complete`` and ``naturalWidth > 0``), which a
headless browser can read back.

Publication: every file is written under a hidden temp name and moved into place with
``os.replace``. The previous ``report.html`` and ``report.md`` are removed first and
``report.html`` is published last, so a crash part-way leaves no complete-looking report beside
figures of a different run: ``report.html`` present means the whole report is. A write that
fails (disk full) raises :class:`~breve.errors.OutputWriteError` naming the folder, after removing
this attempt's files and the folders it created.

A run that diverged, failed, was interrupted (a signal stopped it; its writer closed it) or is
incomplete (its writer never closed it) still gets a report: a
banner says so, the scorecard is taken from ``summary.json`` or, when the run wrote none,
computed from the published steps, and parts that cannot be computed (no diagnosis with fewer
than 3 steps, a figure whose signal was not logged) are replaced by a note saying why.
"""

from __future__ import annotations

import base64
import html
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from breve.diagnostics.diagnose import SIGNALS, Diagnosis, DiagnosisError, diagnose
from breve.diagnostics.figures import FIGURES, FILE_NAMES, FigureUnavailable, atomic_write
from breve.errors import BreveError, OutputWriteError
from breve.runlog import RunReader, open_run

REPORT_DIR = "report"
FIGURE_DIR = "figures"
HTML_NAME = "report.html"
MARKDOWN_NAME = "report.md"
#: The standalone 3D replay ``breve view RUN_DIR --record`` writes (breve.viewer.RECORDING_NAME):
#: linked from the report when it exists.
REPLAY_NAME = "replay.html"

#: Figure key -> (title, caption).
CAPTIONS: dict[str, tuple[str, str]] = {
    "pose_errors": ("Pose errors",
                    "Camera position error pe_err and CoM position error pc_err [m] against time; the shaded "
                    "span precedes the scored window."),
    "pointing": ("Pointing",
                 "Bus pointing error z_b_err_deg and camera axis error z_e_err_deg [deg] against time."),
    "coverage": ("Coverage growth", "Inspected surface fraction against time."),
    "conditioning": ("Conditioning",
                     "Smallest singular values of Gamma (s_min_G, with the conditioning ramp's thresholds) and "
                     "of the arm Jacobian (s_min_J, with the reconstruction's Tikhonov onset), each scaled to its "
                     "own range, and the conditioning ramp gamma."),
    "stability": ("Damping stability number",
                  "dt * mu_max logged each step, against the run's damping law's own stability limit "
                  "(shaded above it: 2 for explicit damping, 2 N for N explicit substeps). The implicit laws "
                  "have no limit on their own model (nothing shaded)."),
    "actuators": ("Actuator margin",
                  "Held reaction-wheel torque and thruster force per bus axis over the whole log, against "
                  "their limits (which are per axis): how close the mission comes to saturating its actuators "
                  "(poles included). The peaks in the title are per axis; the scorecard's wheel-torque row is "
                  "the norm of the three axes, so it reads between 1 and sqrt(3) times the per-axis peak."),
    "hardware": ("Bus hardware",
                 "On a bus with thrusters and wheels (bus.thrusters, bus.wheels): each wheel's momentum "
                 "J Omega over its capacity against the gate's 1, each thruster's on-time over the control "
                 "period (one row per thruster, dark = firing the whole period), and the propellant burnt "
                 "over the budget bus.propellant_mass. Not drawn on the idealised bus."),
    "bus_rate": ("Bus rate over the diagnosis window",
                 "Bus rate omega_b [rad/s] over the diagnosis window, a zoom on its last steps, and the "
                 "diagnosed signal projected on its dominant SVD direction: a period-2 ripple "
                 "alternates sign every step."),
    "lag1": ("Lag-1 per SVD direction",
             "Lag-1 correlation coefficient of the diagnosed signal projected on each SVD direction of the "
             "window; bars below -0.5 (period-2) are red, above +0.5 (smooth) green."),
    "navigation": ("Navigation estimates",
                   "With navigation.enabled: the attitude estimate's error per bus axis [arcsec] and the CoM "
                   "position estimate's per world axis [mm] (truth less estimate), inside the filters' own "
                   "+-3 sigma bands (shaded). Not drawn without navigation."),
}

_STATUS_TEXT = {
    "complete": "the run finished and closed its log",
    "diverged": "the divergence guard stopped the run; the report covers the steps logged before it",
    "failed": "the run stopped on an error; the report covers the steps logged before it",
    "incomplete": ("the run's writer never closed it (it crashed, was killed, or is still running); "
                   "the report covers the published steps only and is not final"),
    "interrupted": ("a signal (SIGINT or SIGTERM) stopped the run at the end of a step and its writer closed "
                    "the log; the report covers the steps run before it"),
}


@dataclass(frozen=True)
class ReportPaths:
    """What :func:`write_report` wrote.

    Attributes:
        html: ``report.html``.
        markdown: ``report.md``.
        figures: the PNGs drawn, in report order.
        notes: one line per part left out (figure not drawn, no diagnosis, scorecard computed) and why.
        verdict: the diagnosis verdict, or None when the run could not be diagnosed.
    """

    html: Path
    markdown: Path
    figures: list[Path]
    notes: tuple[str, ...] = field(default=())
    verdict: str | None = None


@dataclass
class _Content:
    """Everything both renderers show, as plain strings (escaped by each renderer)."""

    title: str
    subtitle: str
    status: str
    status_text: str
    gate_verdict: str | None   # the scorecard's "PASS" / "FAIL", None without a scorecard
    verdict_text: str     # why it fails (the gated rows that did not pass), "" otherwise
    facts: list[tuple[str, str]]
    scorecard: dict | None
    scorecard_source: str
    diagnosis: Diagnosis | None
    diagnosis_title: str
    diagnosis_rows: list[tuple[str, str, str]]
    figures: list[tuple[str, Path | None, str]]   # key, path or None, note when None
    provenance: list[tuple[str, str]]
    notes: list[str]
    replay: str | None = None   # relative link to RUN_DIR/replay.html when it exists


# ---- gathering ---------------------------------------------------------------------------------

def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _scorecard(reader: RunReader) -> tuple[dict | None, str]:
    summary = reader.summary or {}
    card = summary.get("scorecard")
    if isinstance(card, dict) and isinstance(card.get("rows"), list):
        return card, "from summary.json"
    try:
        from breve.control.digital import dt_mu_max_note
        from breve.metrics import compute_scorecard
        from breve.spec import load_spec

        spec = load_spec(reader.spec)
        card = compute_scorecard(reader, None, spec.scored_gates, spec.metrics.window_start,
                                 notes={"dt_mu_max": dt_mu_max_note(spec.controller,
                                                                    summary.get("period_map"))}).to_json()
    except (BreveError, ValueError, KeyError, TypeError) as exc:
        return None, f"unavailable: the run wrote no summary.json and the scorecard cannot be computed ({exc})"
    return card, f"computed from the {reader.n_steps} published steps (the run wrote no summary.json)"


def _damping_law(reader: RunReader) -> tuple[str, str]:
    """(the damping law as the spec names it, the reduced step behind it).

    The first is ``controller.damping`` with its resolved options (``explicit_substeps
    (substeps 10)``; an option left to its default is shown with the default's value); the second
    the registered step's name (``imex_euler``), a detail. A run written before the manifest
    recorded ``controller`` falls back to its spec, then to the manifest's ``integrator``.
    """
    m = reader.manifest
    rec = m.get("controller") if isinstance(m.get("controller"), dict) else {}
    spec_ctrl = reader.spec.get("controller") if isinstance(reader.spec, dict) else None
    spec_ctrl = spec_ctrl if isinstance(spec_ctrl, dict) else {}
    step = str(rec.get("damping_law") or rec.get("damping_integrator") or m.get("integrator") or "?")  # older runs
    law = rec.get("damping") or spec_ctrl.get("damping")
    if not law:
        return f"unknown (the run records only its step, {step})", step
    options = spec_ctrl.get("damping_options") if isinstance(spec_ctrl.get("damping_options"), dict) else {}
    try:   # the options the law ran with, defaults included (explicit_substeps: substeps 10)
        from breve.control.digital import damping_law
        from breve.spec import load_spec

        options = dict(damping_law(load_spec(reader.spec).controller).options)
    except (BreveError, ValueError, KeyError, TypeError):
        pass
    opts = ", ".join(f"{k} {_fmt(v)}" for k, v in sorted(options.items()))
    return f"{law} ({opts})" if opts else str(law), step


def _plant_fact(plant: dict) -> str:
    """``multibody, pinocchio, rk4 at 0.015 s``: the manifest's plant record (its own integrator)."""
    parts = ", ".join(str(plant[k]) for k in ("model", "backend", "integrator") if plant.get(k))
    return parts + (f" at {plant['dt']:g} s" if isinstance(plant.get("dt"), (int, float)) else "")


def _verdict(card: dict | None) -> tuple[str | None, str]:
    """("PASS" / "FAIL" or None without a scorecard, the gated rows that did not pass)."""
    if card is None:
        return None, ""
    if card.get("passed"):
        return "PASS", ""
    bad = [f"{r.get('label') or r.get('name', '?')} {str(r.get('status', '?')).upper()}"
           + (f" ({r['note']})" if r.get("status") == "n/a" and r.get("note") else "")
           for r in card.get("rows", []) if r.get("op") is not None and r.get("status") != "pass"]
    return "FAIL", ("gated rows not passed: " + "; ".join(bad)) if bad else "the scorecard does not pass"


def _diagnosis_rows(d: Diagnosis) -> tuple[str, list[tuple[str, str, str]]]:
    """The rows of :meth:`Diagnosis.table` (so the report and ``breve diagnose`` always agree)."""
    table = d.table()
    cols = [[str(c) for c in col.cells] for col in table.columns]
    rows = [tuple(col[i] if i < len(col) else "" for col in cols[:3]) for i in range(table.row_count)]
    return str(table.title or ""), rows


def _gather(reader: RunReader, run_dir: Path, window, signal: str, fig_dir: Path) -> _Content:
    m = reader.manifest
    notes: list[str] = []
    status = reader.status
    status_text = _STATUS_TEXT.get(status, status)
    err = reader.error
    if err:
        msg = err.get("message") or ", ".join(f"{k} {v}" for k, v in err.items())
        kind = f"{err['type']}: " if err.get("type") else ""
        status_text += f" ({kind}{msg})"
    stop = reader.interrupt if status == "interrupted" else None
    if stop:
        at = f" at t = {stop['t']:.1f} s" if isinstance(stop.get("t"), (int, float)) else ""
        status_text += f" ({stop.get('signal', 'a signal')}{at}, step {stop.get('step', '?')})"
    # A corrupt segment: everything below uses the intact prefix the reader returns; say which.
    coverage = reader.coverage_note
    if coverage:
        notes.append(f"corrupt segments: {coverage}; the figures and the diagnosis use the steps read")
    t = np.asarray(reader.signal("t")) if "t" in reader.signals() else np.zeros(0)
    summary = reader.summary or {}
    name = str(m.get("name") or run_dir.name)
    law, step = _damping_law(reader)
    plant = m.get("plant") if isinstance(m.get("plant"), dict) else {}
    facts = [
        ("run directory", str(run_dir)),
        ("status", status),
        ("controller.damping", f"{law}; reduced step {step}"),
        ("dt", f"{m['dt']:g} s" if isinstance(m.get("dt"), (int, float)) else "?"),
        ("steps", f"{reader.n_steps}" + (" (published so far)" if status == "incomplete" else "")
         + (f" of {reader.n_steps_listed} read ({len(reader.corrupt_segments)} corrupt segments)" if coverage else "")),
        ("simulated time", f"{t[0]:.2f} to {t[-1]:.2f} s" if t.size else "none"),
        ("robot", str(m.get("robot", "?"))),
        *([("plant", _plant_fact(plant))] if plant else []),
        ("seed", _fmt(m.get("seed"))),
        ("wall time", f"{summary['wall_time_s']:.2f} s" if isinstance(summary.get("wall_time_s"), (int, float))
         else "-"),
        ("stability warning", _fmt(summary.get("stability_warned"))),
        ("created / closed", f"{m.get('created', '?')} / {m.get('closed', 'not closed')}"),
    ]

    card, card_source = _scorecard(reader)
    if card is None or "computed" in card_source:
        notes.append(f"scorecard {card_source}")
    verdict, verdict_text = _verdict(card)
    facts[1] = ("status", f"{status} · scorecard {verdict}" if verdict else status)

    diagnosis, diag_title, diag_rows = None, "", []
    try:
        diagnosis = diagnose(run_dir, window, signal)
        diag_title, diag_rows = _diagnosis_rows(diagnosis)
    except (BreveError, ValueError, np.linalg.LinAlgError) as exc:
        notes.append(f"no diagnosis: {exc}")

    figures: list[tuple[str, Path | None, str]] = []
    for key, (func, needs_diagnosis) in FIGURES.items():
        try:
            if needs_diagnosis:
                if diagnosis is None:
                    raise FigureUnavailable("the run could not be diagnosed")
                path = func(reader, fig_dir, diagnosis)
            elif key == "stability":
                path = func(reader, fig_dir)  # against the run's own damping law
            else:
                path = func(reader, fig_dir)
            figures.append((key, path, ""))
        except FigureUnavailable as exc:
            figures.append((key, None, str(exc)))
            notes.append(f"figure {FILE_NAMES[key]} not drawn: {exc}")

    prov = m.get("provenance") or {}
    provenance = [(k, _fmt(v)) for k, v in prov.items()] if isinstance(prov, dict) else []
    provenance.append(("spec_sha256", str(m.get("spec_sha256", "-"))))
    provenance.append(("run-log format", f"{m.get('format', '?')} v{m.get('format_version', '?')}"))
    facts_d = dict(facts)
    subtitle = (f"{_badge_text(status, verdict)}, controller.damping {law}, dt {facts_d['dt']}, "
                f"{reader.n_steps} steps, t {facts_d['simulated time']}")
    return _Content(
        title=f"breve run report: {name}", subtitle=subtitle, status=status, status_text=status_text,
        gate_verdict=verdict, verdict_text=verdict_text, facts=facts,
        scorecard=card, scorecard_source=card_source, diagnosis=diagnosis, diagnosis_title=diag_title,
        diagnosis_rows=diag_rows, figures=figures, provenance=provenance, notes=notes,
        replay=(os.path.relpath(run_dir / REPLAY_NAME, fig_dir.parent) if (run_dir / REPLAY_NAME).is_file() else None),
    )


def _badge_text(status: str, verdict: str | None) -> str:
    """``complete · FAIL``: the run's status and its scorecard's verdict (the status alone without one)."""
    return f"{status} · {verdict}" if verdict else status


def _score_rows(card: dict) -> list[tuple[str, str, str, str, str, str]]:
    rows = []
    for r in card.get("rows", []):
        op, lim = r.get("op"), r.get("limit")
        limit = "" if op is None else f"{op} {lim:g}" if isinstance(lim, (int, float)) else f"{op} {lim}"
        rows.append((str(r.get("label") or r.get("name", "?")), _fmt(r.get("value")), str(r.get("unit") or ""), limit,
                     str(r.get("status", "?")).upper(), str(r.get("note") or "")))
    return rows


def _score_summary(card: dict) -> str:
    w = card.get("window") or {}
    start = w.get("start")
    where = f"t >= {start:g} s" if isinstance(start, (int, float)) else "all steps"
    overall = "PASS" if card.get("passed") else "FAIL"
    return (f"overall: {overall} ({card.get('n_gated', '?')} gated, {card.get('n_failed', '?')} failed, "
            f"{card.get('n_na', '?')} n/a); scored window {where}: {w.get('n_steps', '?')} of "
            f"{w.get('n_total', '?')} steps")


# ---- Markdown ----------------------------------------------------------------------------------

_MD_ESCAPES = (
    (re.compile(r"([\\|*`])"), r"\\\1"),    # backslash, table pipe, emphasis, code
    (re.compile(r"<(?=[A-Za-z/!?])"), r"\\<"),  # what could open an HTML tag
    (re.compile(r"\]\("), r"]\\("),           # what could close a link or image
    (re.compile(r"&(?=#?\w+;)"), r"\\&"),      # what could be an entity
)


def _md(text: str) -> str:
    """Escape text for a Markdown table cell or paragraph (kept readable as plain text: only what
    Markdown would interpret inline is escaped)."""
    out = str(text).replace("\n", " ")
    for pattern, repl in _MD_ESCAPES:
        out = pattern.sub(repl, out)
    return out


def _md_table(header: tuple[str, ...], rows) -> list[str]:
    lines = ["| " + " | ".join(_md(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_md(c) for c in row) + " |" for row in rows]
    return lines


def _render_markdown(c: _Content) -> str:
    L = [f"# {_md(c.title)}", "", f"**{_md(c.subtitle)}**", ""]
    if c.status != "complete":
        L += [f"> **Run {_md(_badge_text(c.status.upper(), c.gate_verdict))}**: {_md(c.status_text)}", ""]
    elif c.gate_verdict == "FAIL":
        L += [f"> **Run {_md(_badge_text(c.status.upper(), c.gate_verdict))}**: {_md(c.status_text)}, but its "
              f"scorecard fails: {_md(c.verdict_text)}.", ""]
    L += _md_table(("run", ""), c.facts) + [""]
    if c.replay:
        L += [f"[3D replay]({c.replay}) (`breve view --record`: opens in a browser without a server)", ""]
    L += ["## Scorecard", ""]
    if c.scorecard is None:
        L += [_md(f"Scorecard {c.scorecard_source}."), ""]
    else:
        L += _md_table(("gate", "value", "unit", "limit", "result", "note"), _score_rows(c.scorecard))
        L += ["", _md(_score_summary(c.scorecard)) + f" ({_md(c.scorecard_source)}).", ""]
    L += ["## Ripple diagnosis", ""]
    if c.diagnosis is None:
        L += [_md(next((n for n in c.notes if n.startswith("no diagnosis")), "no diagnosis")) + ".", ""]
    else:
        L += [_md(c.diagnosis_title), ""]
        L += _md_table(("evidence", "value", "reads"), c.diagnosis_rows)
        L += ["", f"**Verdict: {_md(c.diagnosis.verdict)}**: {_md(c.diagnosis.reason)}", ""]
    L += ["## Figures", ""]
    for key, path, note in c.figures:
        title, caption = CAPTIONS[key]
        if path is None:
            L += [f"### {_md(title)}", "", f"*Not drawn ({_md(FILE_NAMES[key])}): {_md(note)}.*", ""]
        else:
            L += [f"### {_md(title)}", "", f"![{_md(title)}]({FIGURE_DIR}/{path.name})", "", _md(caption), ""]
    L += ["## Provenance", ""]
    L += _md_table(("item", "value"), c.provenance) + [""]
    if c.notes:
        L += ["Notes:", ""] + [f"- {_md(n)}" for n in c.notes] + [""]
    return "\n".join(L)


# ---- HTML --------------------------------------------------------------------------------------

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; color: #222; margin: 0 auto; max-width: 1100px;
       padding: 1.5em; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
.subtitle { font-size: 1.05em; color: #555; margin-top: 0; }
h2 { border-bottom: 2px solid #ddd; padding-bottom: 0.2em; margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
table.evidence td:first-child { white-space: pre-wrap; }
table.facts td.key { font-weight: bold; background: #f7f7f7; }
td.num { text-align: right; font-family: "DejaVu Sans Mono", monospace; }
.badge { display: inline-block; padding: 0.1em 0.6em; border-radius: 0.8em; color: #fff; font-weight: bold; }
.s-complete { background: #2e7d32; } .s-diverged, .s-failed { background: #c62828; }
.s-incomplete, .s-interrupted { background: #ef6c00; }
.badge.v-fail { background: #c62828; }
.banner { border-left: 6px solid #c62828; background: #fdecea; padding: 0.6em 1em; margin: 1em 0; }
.banner.s-incomplete-b { border-color: #ef6c00; background: #fff3e0; }
tr.r-pass td.res { color: #2e7d32; font-weight: bold; } tr.r-fail td.res { color: #c62828; font-weight: bold; }
tr.r-na td.res { color: #888; }
.verdict { padding: 0.7em 1em; margin: 1em 0; border-radius: 4px; background: #eef3fb; border-left: 6px solid #1565c0; }
.verdict.v-artefact { background: #fdecea; border-color: #c62828; }
.verdict.v-none { background: #e8f5e9; border-color: #2e7d32; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
.missing { color: #8a6d3b; background: #fcf8e3; padding: 0.5em 1em; border-radius: 4px; }
footer { margin-top: 2.5em; font-size: 0.85em; color: #555; border-top: 1px solid #ddd; padding-top: 1em; }
"""

# Sets <body data-images-loaded="loaded/total"> once the page has loaded (read by headless checks).
_SCRIPT = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.querySelectorAll("img[data-figure]"));
  var ok = imgs.filter(function (im) { return im.complete && im.naturalWidth > 0; }).length;
  document.body.dataset.imagesLoaded = ok + "/" + imgs.length;
});
"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _html_table(header, rows, num_cols=(), row_class=None, cell_class=None, table_class="") -> str:
    out = [f'<table class="{_e(table_class)}">' if table_class else "<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>")
    for row in rows:
        cls = f' class="{_e(row_class(row))}"' if row_class else ""
        cells = []
        for i, cell in enumerate(row):
            klass = ["num"] if i in num_cols else []
            if cell_class and cell_class(i):
                klass.append(cell_class(i))
            attr = f' class="{" ".join(klass)}"' if klass else ""
            cells.append(f"<td{attr}>{_e(cell)}</td>")
        out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _render_html(c: _Content, embed: bool) -> str:
    H = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
         '<meta name="viewport" content="width=device-width, initial-scale=1">',
         f"<title>{_e(c.title)}</title>", f"<style>{_CSS}</style>", "</head>",
         f'<body data-status="{_e(c.status)}" data-scorecard="{_e(c.gate_verdict or "none")}">',
         f'<h1>{_e(c.title)} <span class="badge s-{_e(c.status)}'
         f'{" v-fail" if c.gate_verdict == "FAIL" else ""}">{_e(_badge_text(c.status, c.gate_verdict))}</span></h1>',
         f'<p class="subtitle">{_e(c.subtitle)}</p>']
    if c.status != "complete":
        extra = " s-incomplete-b" if c.status in ("incomplete", "interrupted") else ""
        H.append(f'<div class="banner{extra}" data-run-status="{_e(c.status)}"><strong>Run '
                 f'{_e(_badge_text(c.status.upper(), c.gate_verdict))}</strong>: {_e(c.status_text)}</div>')
    elif c.gate_verdict == "FAIL":
        H.append(f'<div class="banner" data-run-status="{_e(c.status)}" data-scorecard="FAIL"><strong>Run '
                 f'{_e(_badge_text(c.status.upper(), c.gate_verdict))}</strong>: {_e(c.status_text)}, '
                 f'but its scorecard fails: {_e(c.verdict_text)}.</div>')
    H.append(_html_table(None, c.facts, cell_class=lambda i: "key" if i == 0 else "", table_class="facts"))
    if c.replay:
        H.append(f'<p id="replay"><a href="{_e(c.replay)}">3D replay</a> (<code>breve view --record</code>: '
                 "opens in a browser without a server)</p>")

    H.append('<h2 id="scorecard">Scorecard</h2>')
    if c.scorecard is None:
        H.append(f'<p class="missing">Scorecard {_e(c.scorecard_source)}.</p>')
    else:
        H.append(_html_table(
            ("gate", "value", "unit", "limit", "result", "note"), _score_rows(c.scorecard), num_cols=(1,),
            row_class=lambda r: "r-" + r[4].lower().replace("/", ""), cell_class=lambda i: "res" if i == 4 else ""))
        H.append(f"<p>{_e(_score_summary(c.scorecard))} ({_e(c.scorecard_source)}).</p>")

    H.append('<h2 id="diagnosis">Ripple diagnosis</h2>')
    if c.diagnosis is None:
        note = next((n for n in c.notes if n.startswith("no diagnosis")), "no diagnosis")
        H.append(f'<p class="missing">{_e(note)}.</p>')
    else:
        H.append(f"<p>{_e(c.diagnosis_title)}</p>")
        H.append(_html_table(("evidence", "value", "reads"), c.diagnosis_rows, num_cols=(1,), table_class="evidence"))
        v = c.diagnosis.verdict
        vclass = {"sampled-data instability": "v-artefact", "plant integration artefact": "v-artefact",
                  "diverged": "v-artefact", "no ripple": "v-none"}.get(v, "v-ct")
        H.append(f'<div class="verdict {vclass}" data-verdict="{_e(v)}"><strong>Verdict: {_e(v)}</strong>: '
                 f"{_e(c.diagnosis.reason)}</div>")

    H.append('<h2 id="figures">Figures</h2>')
    for key, path, note in c.figures:
        title, caption = CAPTIONS[key]
        name = FILE_NAMES[key]
        if path is None:
            H.append(f'<p class="missing" data-figure-missing="{_e(name)}"><strong>{_e(title)}</strong> '
                     f"not drawn: {_e(note)}.</p>")
            continue
        rel = f"{FIGURE_DIR}/{path.name}"
        src = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii") if embed else rel
        H.append(f'<figure id="fig-{_e(key)}"><a href="{_e(rel)}"><img src="{_e(src)}" data-figure="{_e(name)}" '
                 f'alt="{_e(title)}"></a><figcaption><strong>{_e(title)}</strong> ({_e(name)}): '
                 f"{_e(caption)}</figcaption></figure>")

    H.append('<footer id="provenance"><h2>Provenance</h2>')
    H.append(_html_table(("item", "value"), c.provenance))
    if c.notes:
        H.append("<p>Notes:</p><ul>" + "".join(f"<li>{_e(n)}</li>" for n in c.notes) + "</ul>")
    H.append(f"<p>Figures {'embedded as base64 data URIs' if embed else 'linked from ' + FIGURE_DIR + '/'}; "
             f"written by breve's report writer.</p></footer>")
    H.append(f"<script>{_SCRIPT}</script>")
    H += ["</body>", "</html>", ""]
    return "\n".join(H)


# ---- entry point -------------------------------------------------------------------------------

def _missing_folders(path: Path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first: what ``mkdir(parents=True)``
    would create."""
    missing = []
    while not path.exists() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


def _undo_partial_report(out: Path, fig_dir: Path, before: set[str], created: list[Path], pages: bool) -> None:
    """After a failed write: remove this attempt's files (the figures that were not there before;
    with ``pages``, once the old pages were unpublished, ``report.md`` and ``report.html``: a
    Markdown page alone would look like a whole report) and the folders it created, so that
    nothing half-written is left behind."""
    for name in FILE_NAMES.values():
        if name not in before:
            (fig_dir / name).unlink(missing_ok=True)
    if pages:
        for page in (out / HTML_NAME, out / MARKDOWN_NAME):
            page.unlink(missing_ok=True)
    for folder in created:   # deepest first; only if empty (rmdir refuses otherwise)
        try:
            folder.rmdir()
        except OSError:
            break

def write_report(run_dir: str | Path, out_dir: str | Path | None = None,
                 window: tuple[float | None, float | None] = (None, None), signal: str = "v_breve",
                 embed: bool = True) -> ReportPaths:
    """Write the report of a run directory (see the module docstring for the layout).

    Args:
        run_dir: a breve run directory (complete, diverged, failed, interrupted or incomplete).
        out_dir: where to write; default ``<run_dir>/report/``.
        window: diagnosis window (t0, t1) [s], either side None for the default
            (``metrics.window_start`` to the end of the log, as ``breve diagnose``).
        signal: diagnosed signal, ``"v_breve"`` or ``"omega_b"``.
        embed: embed the figures in ``report.html`` as base64 data URIs (True) or link them.

    Returns:
        :class:`ReportPaths`.

    Raises:
        DiagnosisError: unknown ``signal``; a window ``breve diagnose`` refuses (reversed, outside
            the run, too short), with its message, before anything is written.
        RunLogError: ``run_dir`` is not a readable run directory.
        OutputWriteError: the report cannot be written (disk full, no permission); this attempt's
            files and the folders it created are removed first (see :func:`_undo_partial_report`).
    """
    if signal not in SIGNALS:
        raise DiagnosisError(f"--signal must be one of {', '.join(SIGNALS)}, got {signal!r}")
    run_dir = Path(run_dir)
    reader = open_run(run_dir)
    if window != (None, None):  # the window breve diagnose would refuse is refused before writing
        from breve.diagnostics.diagnose import check_window

        check_window(run_dir, window)
    out = Path(out_dir) if out_dir is not None else run_dir / REPORT_DIR
    fig_dir = out / FIGURE_DIR
    html_path, md_path = out / HTML_NAME, out / MARKDOWN_NAME
    created = _missing_folders(fig_dir)
    before = set(os.listdir(fig_dir)) if not created else set()
    unpublished = False
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
        # Unpublish the previous report first: from here until report.html is replaced, no
        # complete-looking report sits beside figures that may already be this run's.
        html_path.unlink(missing_ok=True)
        md_path.unlink(missing_ok=True)
        unpublished = True

        content = _gather(reader, run_dir, window, signal, fig_dir)
        drawn = {p.name for _, p, _ in content.figures if p is not None}
        for name in FILE_NAMES.values():   # stale figures of an earlier report
            if name not in drawn:
                (fig_dir / name).unlink(missing_ok=True)

        atomic_write(md_path, _render_markdown(content).encode("utf-8"))
        atomic_write(html_path, _render_html(content, embed).encode("utf-8"))   # last: the report is complete
    except BaseException as exc:
        _undo_partial_report(out, fig_dir, before, created, unpublished)
        if isinstance(exc, OSError):   # disk full, no permission: one line for the command line
            raise OutputWriteError(f"cannot write the report ({exc}); nothing of it was left behind: free space "
                                   "on that disk or write the report elsewhere with --out DIR", str(out)) from exc
        raise
    return ReportPaths(
        html=html_path, markdown=md_path, figures=[p for _, p, _ in content.figures if p is not None],
        notes=tuple(content.notes), verdict=content.diagnosis.verdict if content.diagnosis else None,
    )


__all__ = ["CAPTIONS", "FIGURE_DIR", "HTML_NAME", "MARKDOWN_NAME", "REPORT_DIR", "ReportPaths", "write_report"]
