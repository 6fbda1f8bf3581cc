"""The run report: figures, Markdown and HTML of short legacy, imex, diverged and incomplete runs,
atomic publication, and a headless-browser check that every figure loads (skipped without Chromium)."""

from __future__ import annotations

import base64
import html
import os
import re
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

import breve
from breve.diagnostics import DiagnosisError
from breve.diagnostics import report as report_mod
from breve.diagnostics.figures import FILE_NAMES
from breve.diagnostics.report import write_report
from breve.runlog import RunWriter, open_run
from breve.sim.loop import StabilityWarning

SPECS = Path(__file__).resolve().parents[1] / "specs"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CHROMIUM_SKIP = "install Debian's chromium to run the browser check; .ci/run installs it"


def _short(seconds: float, *extra: str) -> list[str]:
    return [f"simulation.duration={seconds}", "simulation.termination=duration", *extra]


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: first chunk is not IHDR"
    return struct.unpack(">II", data[16:24])


def expected_figures(run_dir: Path) -> set[str]:
    names = set(FILE_NAMES.values())
    signals = open_run(run_dir).signals()
    if "coverage" not in signals:
        names.discard(FILE_NAMES["coverage"])
    if "wheel_momentum" not in signals:   # the idealised bus: no hardware to draw
        names.discard(FILE_NAMES["hardware"])
    if "nav_attitude_error_B_deg" not in signals:   # navigation off
        names.discard(FILE_NAMES["navigation"])
    return names


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A shortened legacy run (the ripple is developed after ~100 s) and reference run, ~2.5 s each."""
    base = tmp_path_factory.mktemp("report_runs")
    with pytest.warns(StabilityWarning):
        legacy = breve.run(SPECS / "legacy_explicit.yaml", out=base / "legacy", overrides=_short(150)).run_dir
    # the law on the idealised bus: on the bus hardware the doctor misreads the pulses' step-scale
    # jumps in 120 s as a plant integration artefact (the closing note of the hardware issue)
    imex = breve.run(SPECS / "inspection_ideal.yaml", out=base / "imex", overrides=_short(120)).run_dir
    return {"legacy": legacy, "imex": imex}


@pytest.fixture(scope="module")
def reports(runs):
    """The legacy report with embedded figures (window 100-150 s), the imex one with linked figures."""
    return {
        "legacy": write_report(runs["legacy"], window=(100, 150), embed=True),
        "imex": write_report(runs["imex"], embed=False),
    }


def test_every_figure_is_a_valid_png_referenced_from_both_pages(runs, reports):
    for name, paths in reports.items():
        assert paths.html == runs[name] / "report" / "report.html" and paths.markdown.name == "report.md"
        expected = expected_figures(runs[name])
        assert {p.name for p in paths.figures} == expected, name
        page, md = paths.html.read_text(), paths.markdown.read_text()
        for fig in expected:
            path = runs[name] / "report" / "figures" / fig
            assert path in paths.figures
            width, height = png_size(path)
            assert width > 300 and height > 300, (fig, width, height)
            assert f'data-figure="{fig}"' in page and f'href="figures/{fig}"' in page, (name, fig)
            assert f"](figures/{fig})" in md, (name, fig)
        if FILE_NAMES["coverage"] not in expected:   # left out with a note, not silently
            assert f'data-figure-missing="{FILE_NAMES["coverage"]}"' in page
            assert f"Not drawn ({FILE_NAMES['coverage']})" in md
            assert any("coverage" in n for n in paths.notes)
        assert not list((runs[name] / "report").rglob("*.tmp"))


def test_pages_carry_the_verdict_the_scorecard_and_the_provenance(runs, reports):
    for name, verdict in (("legacy", "sampled-data instability"), ("imex", "no ripple")):
        paths = reports[name]
        assert paths.verdict == verdict
        page, md = paths.html.read_text(), paths.markdown.read_text()
        assert f'data-verdict="{verdict}"' in page and f"Verdict: {verdict}" in md
        reader = open_run(runs[name])
        rows = reader.summary["scorecard"]["rows"]
        assert rows
        for row in rows:
            assert html.escape(row["label"]) in page, row["label"]
            assert row["status"].upper() in page
        manifest = reader.manifest
        for text in (manifest["integrator"], manifest["spec_sha256"], manifest["provenance"]["numpy"],
                     "dt * mu_max", "mode alignment", "critical period dt*"):
            assert html.escape(text) in page and text.replace("*", "\\*") in md, (name, text)
        assert page.startswith("<!DOCTYPE html>") and "<style>" in page and 'rel="stylesheet"' not in page


def test_embed_choice_data_uris_or_relative_links(reports):
    legacy, imex = reports["legacy"].html.read_text(), reports["imex"].html.read_text()
    uris = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)" data-figure="([^"]+)"', legacy)
    assert len(uris) == len(reports["legacy"].figures)
    for b64, fig in uris:   # the embedded bytes are the published file's
        assert base64.b64decode(b64) == (reports["legacy"].html.parent / "figures" / fig).read_bytes()
    assert "data:image/png" not in imex
    assert len(re.findall(r'<img src="figures/[a-z0-9_]+\.png" data-figure=', imex)) == len(reports["imex"].figures)


def _incomplete_copy(src: Path, dst: Path, n_steps: int, name: str) -> RunWriter:
    """A run whose writer is left open (as after a SIGKILL): ``n_steps`` appended, 500 per segment."""
    reader = open_run(src)
    keep = {k: v for k, v in reader.manifest.items()
            if k in ("provenance", "dt", "integrator", "robot", "seed", "spec_sha256")}
    writer = RunWriter(dst, reader.spec, {**keep, "name": name}, segment_steps=500)
    arrays = {s: reader.signal(s) for s in reader.signals()}
    for k in range(n_steps):
        writer.append({s: a[k] for s, a in arrays.items()})
    return writer   # never closed


def test_incomplete_and_empty_runs_still_render_and_say_so(runs, tmp_path):
    name = "<b>half</b> & run"
    writer = _incomplete_copy(runs["legacy"], tmp_path / "incomplete", 1100, name)
    assert open_run(writer.run_dir).status == "incomplete" and open_run(writer.run_dir).n_steps == 1000
    paths = write_report(writer.run_dir, window=(None, None))
    page, md = paths.html.read_text(), paths.markdown.read_text()
    assert 'data-run-status="incomplete"' in page and "never closed" in page and "Run INCOMPLETE" in md
    assert "computed from the 1000 published steps" in page   # no summary.json: scorecard from the log
    assert html.escape(name) in page and name not in page      # run name escaped
    assert "\\<b>half\\</b>" in md
    assert {p.name for p in paths.figures} == expected_figures(writer.run_dir)
    for p in paths.figures:
        assert png_size(p)[1] > 300

    empty = RunWriter(tmp_path / "empty", open_run(runs["legacy"]).spec, {"name": "empty"})
    paths = write_report(empty.run_dir)
    page = paths.html.read_text()
    assert paths.figures == [] and paths.verdict is None
    assert 'data-run-status="incomplete"' in page and "no diagnosis" in page and "data-figure-missing" in page


def test_diverged_run_renders_with_its_divergence(tmp_path):
    with pytest.warns(StabilityWarning):
        res = breve.run(SPECS / "legacy_explicit.yaml", out=tmp_path / "div",
                        overrides=_short(20, "simulation.dt=0.05"))
    assert res.status == "diverged"
    paths = write_report(res.run_dir, out_dir=tmp_path / "div_report")
    page = paths.html.read_text()
    assert paths.html.parent == tmp_path / "div_report"
    assert 'data-run-status="diverged"' in page and html.escape(res.outcome.divergence.as_dict()["message"]) in page
    assert paths.figures and paths.verdict == "diverged" and 'data-verdict="diverged"' in page


def test_a_crash_leaves_no_complete_looking_report_and_a_rewrite_drops_stale_figures(runs, reports, monkeypatch,
                                                                                     tmp_path):
    out = tmp_path / "rep"
    shutil.copytree(reports["imex"].html.parent, out)
    stale = out / "figures" / FILE_NAMES["coverage"]
    stale.write_bytes(PNG_MAGIC)

    def boom(*_args, **_kw):
        raise RuntimeError("simulated crash while rendering")

    monkeypatch.setattr(report_mod, "_render_html", boom)
    with pytest.raises(RuntimeError, match="simulated crash"):
        write_report(runs["imex"], out_dir=out)
    assert not (out / "report.html").exists()   # the old page is gone, the new one never appeared
    assert not list(out.rglob("*.tmp"))
    monkeypatch.undo()

    # The rewrite cannot draw the coverage figure, so the stale one must go.
    def unavailable(*_args, **_kw):
        raise report_mod.FigureUnavailable("no coverage in this rewrite")

    monkeypatch.setitem(report_mod.FIGURES, "coverage", (unavailable, False))
    paths = write_report(runs["imex"], out_dir=out)
    assert paths.html.exists() and not stale.exists()
    with pytest.raises(DiagnosisError, match="--signal"):
        write_report(runs["imex"], out_dir=out, signal="q")


def _chromium() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).exists():
            return candidate
    return None


def _chromium_run(binary: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--virtual-time-budget=5000", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr[-2000:]}"
    return proc


def test_headless_browser_loads_every_figure(reports, tmp_path):
    binary = _chromium()
    if binary is None:
        if os.environ.get("CI"):  # CI promises the browser check: its absence is a failure there
            pytest.fail("Chromium is missing under CI=true; .ci/run installs it")
        pytest.skip(CHROMIUM_SKIP)
    from matplotlib.image import imread

    for name, paths in reports.items():
        url = paths.html.resolve().as_uri()
        dom = _chromium_run(binary, tmp_path / f"profile-{name}-dom", "--dump-dom", url).stdout
        n = len(paths.figures)
        match = re.search(r'<body[^>]*data-images-loaded="(\d+)/(\d+)"', dom)
        assert match, f"{name}: the page's load script did not run; body tag: {re.findall(r'<body[^>]*>', dom)}"
        assert (int(match[1]), int(match[2])) == (n, n), f"{name}: {match[0]}"

        shot = tmp_path / f"{name}.png"
        _chromium_run(binary, tmp_path / f"profile-{name}-shot", "--hide-scrollbars", "--window-size=1200,1600",
                      f"--screenshot={shot}", url)
        assert png_size(shot) == (1200, 1600)
        pixels = imread(shot)[..., :3]
        assert shot.stat().st_size > 20_000 and float(np.std(pixels)) > 0.05   # not a blank page


# ---- what a new user reads first: the damping law, the verdict, what each number is -------------

@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """Two 20 s reference runs (~1 s each): the spec's implicit damping and ten-per-step explicit
    substeps written as ``controller.damping_options.substeps=20``. Both end before
    ``metrics.window_start`` (60 s), so their gated rows are n/a and their scorecards FAIL."""
    base = tmp_path_factory.mktemp("short_runs")
    out = {}
    with pytest.warns(Warning):   # the preflight's "ends before metrics.window_start"
        out["implicit"] = breve.run(SPECS / "inspection.yaml", out=base / "implicit", overrides=_short(20)).run_dir
    with pytest.warns(Warning):
        out["substeps"] = breve.run(SPECS / "inspection.yaml", out=base / "substeps", overrides=_short(
            20, "controller.damping=explicit_substeps", "controller.damping_options.substeps=20")).run_dir
    return out


def _subtitle(md: str) -> str:
    return next(line for line in md.splitlines() if line.startswith("**"))


def test_header_names_the_damping_law_the_spec_wrote(short_runs, tmp_path):
    from breve.diagnostics.figures import actuator_plot

    for name, law, step in (("implicit", "implicit", "imex_euler"),
                            ("substeps", "explicit_substeps (substeps 20)", "explicit_euler_substeps")):
        paths = write_report(short_runs[name], out_dir=tmp_path / name, embed=False)
        md, page = paths.markdown.read_text(), paths.html.read_text()
        head = _subtitle(md)
        assert f"controller.damping {law}," in head and step not in head, head
        assert "integrator" not in head, head
        subtitle = re.search(r'<p class="subtitle">([^<]*)</p>', page)[1]
        assert html.escape(f"controller.damping {law},") in subtitle and step not in subtitle, subtitle
        # the step's registered name stays, as a detail of the law's row
        assert f"| controller.damping | {law}; reduced step {step} |" in md
        # and the figures' titles name the law too
        title = actuator_plot(open_run(short_runs[name])).axes[0].get_title()
        assert f"damping {law.replace(' (substeps 20)', '')}" in title and step not in title, title


def _screenshot(binary: str, page: Path, tmp_path: Path) -> np.ndarray:
    from matplotlib.image import imread

    shot = tmp_path / "shot.png"
    _chromium_run(binary, tmp_path / "profile", "--hide-scrollbars", "--window-size=1200,900",
                  f"--screenshot={shot}", page.resolve().as_uri())
    return (imread(shot)[..., :3] * 255).round().astype(int)


def _near(pixels: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    """How many pixels are within ``tol`` of ``rgb`` on every channel."""
    return int(np.count_nonzero(np.all(np.abs(pixels - np.array(rgb)) <= tol, axis=-1)))


GREEN, RED = (46, 125, 50), (198, 40, 40)   # the report's .s-complete and .v-fail badge colours


def test_a_complete_run_whose_scorecard_fails_never_looks_green(short_runs, tmp_path):
    run = short_runs["implicit"]
    reader = open_run(run)
    assert reader.status == "complete" and reader.summary["scorecard"]["passed"] is False
    paths = write_report(run, out_dir=tmp_path / "report", embed=False)
    md, page = paths.markdown.read_text(), paths.html.read_text()

    badge = re.search(r'<span class="badge ([^"]*)">([^<]*)</span>', page)
    assert badge[2] == "complete · FAIL" and "v-fail" in badge[1].split(), badge[0]
    banner = re.search(r'<div class="banner[^"]*"[^>]*><strong>([^<]*)</strong>([^<]*)</div>', page)
    assert banner and banner[1] == "Run COMPLETE · FAIL", page[:3000]
    # the banner says which gates did not pass and why
    assert "inspected fraction of the visible area at the end N/A (no step in the scoring window)" in html.unescape(banner[2])
    # the Markdown says the same, in its bold subtitle and a quoted banner
    assert _subtitle(md).startswith("**complete · FAIL,"), _subtitle(md)
    assert "> **Run COMPLETE · FAIL**: the run finished and closed its log, but its scorecard fails" in md
    assert "| status | complete · scorecard FAIL |" in md

    binary = _chromium()
    if binary is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing under CI=true; .ci/run installs it")
        pytest.skip(CHROMIUM_SKIP)
    # as drawn: the title line holds a red badge and no green at all (measured 0 green and 7951
    # red pixels in the top 90 px; the green badge of before: 4981 green, 0 red)
    top = _screenshot(binary, paths.html, tmp_path)[:90]
    assert _near(top, GREEN) == 0 and _near(top, RED) > 500, (_near(top, GREEN), _near(top, RED))


def test_wheel_torque_figure_is_per_axis_and_the_scorecard_row_is_the_norm(short_runs, tmp_path):
    from breve.diagnostics.figures import actuator_plot

    run = short_runs["implicit"]
    reader = open_run(run)
    fig = actuator_plot(reader)
    title, ylabel = fig.axes[0].get_title(), fig.axes[0].get_ylabel()
    match = re.search(r"wheel torque per-axis peak ([0-9.e+-]+) N m", title)
    assert match, title
    per_axis = float(match[1])
    assert ylabel == "|wheel torque| per bus axis [N m]"
    logged = np.abs(np.asarray(reader.signal("wheel_torque_B")))
    assert per_axis == pytest.approx(logged.max(), rel=1e-3)   # the title's 3 significant digits

    row = next(r for r in reader.summary["scorecard"]["rows"] if r["name"] == "wheel_torque_max")
    assert "norm" in row["label"] and "norm over the 3 components at each step (not per axis)" in row["note"], row
    norm = row["value"]
    # measured 0.00620 (norm) against 0.00577 (per axis): the norm is at least the per-axis peak
    # and at most sqrt(3) times it
    assert per_axis <= norm <= np.sqrt(3) * logged.max() + 1e-12, (norm, per_axis)
    assert norm == pytest.approx(np.linalg.norm(np.asarray(reader.signal("wheel_torque_B")), axis=1).max(), rel=1e-12)

    # the report carries both labels: the scorecard row's note and the figure's caption
    md = write_report(run, out_dir=tmp_path / "report", embed=False).markdown.read_text()
    assert (f"| reaction-wheel torque held, max norm over the whole log | {norm:.4g} | N m |  | REPORT | "
            "whole log; norm over the 3 components at each step (not per axis) |") in md, md
    assert "The peaks in the title are per axis; the scorecard's wheel-torque row is the norm of the three axes" in md
