"""``breve view``: the 3D replay rebuilt from a run directory, its per-face coverage, bad input,
the standalone recording, the command's Ctrl-C, and a headless-Chromium check that scrubbing the
timeline from the page moves the robot."""

from __future__ import annotations

import dataclasses
import base64
import io
import itertools
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import SPECS, diverging_run, short

import breve
from breve.cli import main
from breve.inspection.keepout import robot_bodies
from breve.runlog import RunWriter, open_run
from breve.runlog.errors import RunLogError
from breve.viewer import RECORDING_NAME, frame_steps, load_replay, start_viewer, write_recording
from breve.viewer.facecoverage import NEVER

SHORT_S = 20.0   # simulated seconds of the test runs: 666 steps at controller.dt 0.03 s


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer") / "short"
    res = breve.run(SPECS / "inspection_ideal.yaml", out=out, overrides=short(SHORT_S))
    assert res.status == "complete"
    return out


@pytest.fixture(scope="module")
def replay(run_dir):
    return load_replay(run_dir)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def viewer(replay):
    v = start_viewer(replay, port=_free_port())
    yield v
    v.stop()


def _fk_bodies(robot, q) -> list[pin.SE3]:
    """World poses of the keep-out bodies the viewer draws, by Pinocchio FK in the test."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    return [data.oMi[b.joint] * b.primitive.pose for b in robot_bodies(robot)]


# ---- the replay ---------------------------------------------------------------------------------

def test_frames_follow_the_log(replay):
    assert replay.status == "complete" and replay.n_steps == 666
    np.testing.assert_array_equal(replay.frames, np.arange(666))   # below MAX_FRAMES: every step
    steps = frame_steps(666, 100)   # stride ceil(666 / 100) = 7; 665 = 95 * 7 is the last step already
    assert steps[1] == 7 and steps[-1] == 665 and len(steps) == 96
    assert frame_steps(667, 100)[-2:].tolist() == [665, 666]   # a last step off the stride is kept
    assert replay.frame_of_time(10.0) == 333 and replay.frame_of_time(-1.0) == 0 and replay.frame_of_time(1e9) == 665
    # the reference helix starts where the CoM reference does (the top of the orbit)
    np.testing.assert_allclose(replay.helix_W[0], replay.signals["p_cd"][0], atol=1e-12)


def test_scene_poses_are_the_forward_kinematics_of_the_logged_q(replay, viewer):
    scene, robot = viewer.scene, replay.robot
    names = [b.name for b in robot_bodies(robot)]
    assert len(scene.body_nodes) == len(names) == 14   # bus, 2 capsules per UR3 link, camera
    assert {n.name for n in scene.target_nodes.values()} == {"/target/unseen", "/target/once", "/target/twice",
                                                            "/target/hidden"}
    positions = {}
    for frame in (100, 600):
        scene.show(frame)
        k = int(replay.frames[frame])
        fk = _fk_bodies(robot, replay.q[k])
        for node, M in zip(scene.body_nodes, fk, strict=True):
            # measured: positions equal (0.0), rotations 1.3e-15 apart (matrix -> wxyz -> matrix)
            np.testing.assert_allclose(node.position, M.translation, atol=1e-12)
            R = pin.Quaternion(*node.wxyz).toRotationMatrix()   # wxyz as Pinocchio's (w, x, y, z) constructor
            np.testing.assert_allclose(R, M.rotation, atol=1e-12)
        # the camera frame is where the mission logged the camera (p_e, from its own Pinocchio pass);
        # measured 0.0 apart
        np.testing.assert_allclose(scene.camera_node.position, replay.signals["p_e"][k], atol=1e-12)
        positions[frame] = np.array([n.position for n in scene.body_nodes])
    moved = np.linalg.norm(positions[600] - positions[100], axis=1)
    logged = np.linalg.norm(replay.q[600, :3] - replay.q[100, :3])
    assert logged > 0.05 and moved.min() > 0.01, (logged, moved)   # the whole robot moved, as q says


def test_face_coverage_recompute_matches_the_logged_fraction(replay):
    cov, cov2 = replay.signals["coverage"], replay.signals["coverage_twice"]
    faces = replay.faces
    gap = max(max(abs(a - cov[k]), abs(b - cov2[k])) for k in range(replay.n_steps)
              for a, b in [faces.coverage(k)])
    # measured 0.0 at every step (same poses, same caster, same marking steps): 1e-12 is rounding room
    assert gap <= 1e-12, gap
    assert cov[-1] == pytest.approx(0.1581, abs=1e-4)   # 15.81 % of the satellite after 20 s
    once, twice = faces.coverage(replay.n_steps - 1)
    assert once == pytest.approx(cov[-1], abs=1e-12) and twice == pytest.approx(cov2[-1], abs=1e-12)
    # first and second sightings are marking steps (multiples of inspection.mark_every = 10)
    seen = faces.first_step[faces.first_step != NEVER]
    assert len(seen) > 0 and np.all(seen % 10 == 0)
    assert np.all(faces.second_step[faces.second_step != NEVER] > faces.first_step[faces.second_step != NEVER])
    # deterministic: a second recompute gives the same map
    again = load_replay(replay.run_dir).faces
    np.testing.assert_array_equal(again.first_step, faces.first_step)
    np.testing.assert_array_equal(again.second_step, faces.second_step)


def test_what_no_camera_on_the_band_can_see_is_greyed_out(replay, viewer):
    """The satellite's 44 triangles no camera on the band sees (where the booms enter the bus and
    the panels) are drawn in the pale grey node, the other unseen ones in the unseen grey."""
    faces = replay.faces
    assert int(faces.hidden.sum()) == 44                          # measured 44 of 3308
    viewer.scene.show(665)
    k = int(replay.frames[665])
    unseen = faces.state(k) == 0
    nodes = viewer.scene.target_nodes
    assert nodes["hidden"].visible and len(nodes["hidden"].faces) == int((unseen & faces.hidden).sum())
    assert len(nodes["unseen"].faces) == int((unseen & ~faces.hidden).sum())
    hidden = {tuple(f) for f in np.asarray(nodes["hidden"].faces)}
    assert hidden == {tuple(f) for f in viewer.scene._F[unseen & faces.hidden]}


def test_readout_gives_the_logged_numbers(replay, viewer):
    viewer.scene.show(665)
    text = "\n".join(viewer.scene.readout_lines(665))
    assert "t = 19.95 s (step 666 of 666), run complete" in text
    assert f"coverage once / twice (logged): {100 * replay.signals['coverage'][-1]:.1f}" in text
    assert f"coverage of the visible area (logged, gated): {100 * replay.signals['coverage_visible'][-1]:.1f} %" in text
    assert f"keep-out distance: {replay.signals['keep_out_distance'][-1]:.3f} m" in text
    assert viewer.scene.keep_out_line.visible


# ---- runs that did not finish -------------------------------------------------------------------

def test_incomplete_run_loads(run_dir, tmp_path):
    """A writer that is never closed (a killed run): the published segments are replayed."""
    src = open_run(run_dir)
    signals = {n: src.signal(n) for n in src.signals()}
    w = RunWriter(tmp_path / "killed", src.spec, {}, segment_steps=100)
    for k in range(250):
        w.append({n: a[k] for n, a in signals.items()})
    replay = load_replay(tmp_path / "killed")   # the writer object is alive: manifest says running
    assert replay.status == "incomplete" and replay.n_steps == 200   # two whole segments published
    assert replay.frames[-1] == 199
    assert replay.faces.coverage(199)[0] == pytest.approx(float(signals["coverage"][199]), abs=1e-12)


def test_diverged_run_loads(tmp_path):
    res = diverging_run(tmp_path / "boom")
    replay = load_replay(tmp_path / "boom")
    assert replay.status == "diverged" and replay.n_steps == res.outcome.n_steps
    assert replay.frames[-1] == replay.n_steps - 1   # the last published step, where it stopped
    v = start_viewer(replay, port=_free_port())
    try:
        v.scene.show(len(replay.frames) - 1)
        lines = v.scene.readout_lines(len(replay.frames) - 1)
        assert "run diverged" in lines[0] and lines[1].startswith("stopped: ")
    finally:
        v.stop()


def test_run_with_no_published_step_is_refused(run_dir, tmp_path):
    src = open_run(run_dir)
    w = RunWriter(tmp_path / "empty", src.spec, {}, segment_steps=100)
    w.append({"t": 0.0, "q": src.signal("q")[0]})
    with pytest.raises(RunLogError, match="no published step") as err:
        load_replay(tmp_path / "empty")
    assert str(tmp_path / "empty") in str(err.value)


# ---- bad input ----------------------------------------------------------------------------------

def test_bad_paths_error_naming_the_path(tmp_path, capsys):
    missing = tmp_path / "nope"
    with pytest.raises(RunLogError, match="does not exist") as err:
        load_replay(missing)
    assert str(missing) in str(err.value)
    not_a_run = tmp_path / "plain"
    not_a_run.mkdir()
    with pytest.raises(RunLogError, match="manifest.json is missing"):
        load_replay(not_a_run)
    for path in (missing, not_a_run):
        assert main(["view", str(path), "--no-browser", "--no-progress"]) == 2
        err_text = capsys.readouterr().err
        assert err_text.startswith("error: ") and str(path) in err_text


# ---- recording and the command ------------------------------------------------------------------

def test_recording_is_one_standalone_file(replay, tmp_path):
    path = write_recording(replay, tmp_path / RECORDING_NAME, max_frames=50)
    text = path.read_text(encoding="utf-8")
    assert "window.__VISER_EMBED_DATA__" in text   # the scene is inside the page
    assert "<script" in text and 'src="http' not in text and "src='http" not in text   # nothing fetched
    assert not list(tmp_path.glob(".*.tmp"))


def test_report_links_the_recording(replay, tmp_path):
    from breve.diagnostics.report import REPLAY_NAME, write_report

    assert REPLAY_NAME == RECORDING_NAME
    run = tmp_path / "run"
    shutil.copytree(replay.run_dir, run)
    assert 'id="replay"' not in write_report(run).html.read_text()   # no recording: no link
    assert main(["view", str(run), "--record", "--no-progress"]) == 0
    assert (run / RECORDING_NAME).is_file()
    paths = write_report(run)
    page = paths.html.read_text()
    assert f'<p id="replay"><a href="../{RECORDING_NAME}">' in page
    assert (paths.html.parent / "../replay.html").resolve() == (run / RECORDING_NAME).resolve()
    assert f"[3D replay](../{RECORDING_NAME})" in paths.markdown.read_text()


def test_view_command_serves_until_ctrl_c(run_dir):
    port = _free_port()
    env = {**os.environ, "DISPLAY": ""}   # never open a browser here
    proc = subprocess.Popen([sys.executable, "-m", "breve.cli", "view", str(run_dir), "--port", str(port),
                             "--no-browser", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, stdin=subprocess.DEVNULL)
    try:
        url = None
        for line in proc.stdout:   # "run: ..." then "viewer: URL  (Ctrl-C to stop)"
            if line.startswith("viewer: "):
                url = line.split()[1]
                break
        assert url == f"http://127.0.0.1:{port}", url
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "viewer stopped" in err and "Traceback" not in err


# ---- headless browser ---------------------------------------------------------------------------

def _chromium() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).exists():
            return candidate
    return None


class _Page:
    """One headless-Chromium tab driven over the DevTools protocol (CDP)."""

    def __init__(self, binary: str, profile: Path):
        from websockets.sync.client import connect

        self.proc = subprocess.Popen(
            [binary, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--remote-debugging-port=0", "--window-size=1200,800", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
        active = profile / "DevToolsActivePort"   # Chromium writes its port here once it listens
        deadline = time.monotonic() + 60
        while not (active.exists() and len(active.read_text().split()) >= 2):
            assert self.proc.poll() is None and time.monotonic() < deadline, "Chromium did not start"
            time.sleep(0.1)
        port = int(active.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            target = next(t for t in json.load(r) if t["type"] == "page")
        self.ws = connect(target["webSocketDebuggerUrl"], max_size=None, open_timeout=20)
        self._ids = itertools.count(1)

    def call(self, method: str, **params) -> dict:
        i = next(self._ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == i:
                assert "error" not in msg, msg
                return msg["result"]

    def js(self, expression: str):
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True)["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.js(expression)
            if value:
                return value
            time.sleep(0.2)
        raise AssertionError(f"timed out waiting for {expression}; page text: {self.js('document.body.innerText')!r}")

    def key(self, name: str, code: int) -> None:
        for kind in ("keyDown", "keyUp"):
            self.call("Input.dispatchKeyEvent", type=kind, key=name, code=name, windowsVirtualKeyCode=code)

    def screenshot(self) -> np.ndarray:
        from matplotlib.image import imread

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return imread(io.BytesIO(png), format="png")[..., :3]

    def screenshot_when(self, drawn, timeout: float = 60.0) -> np.ndarray:
        """The first screenshot for which ``drawn(image)`` holds, polled until ``timeout`` [s]:
        headless Chromium's software WebGL draws its first frames after the page reports ready,
        and how long after depends on the machine's load (a fixed 2 s sleep once captured a blank
        view), so the tests wait for the frame instead of a time."""
        deadline = time.monotonic() + timeout
        while True:
            image = self.screenshot()
            if drawn(image) or time.monotonic() > deadline:
                return image
            time.sleep(0.25)

    def close(self) -> None:
        self.ws.close()
        self.proc.terminate()
        self.proc.wait(timeout=30)


@pytest.fixture
def page(tmp_path):
    binary = _chromium()
    if binary is None:
        if os.environ.get("CI"):   # CI promises the browser check: its absence is a failure there
            pytest.fail("Chromium is missing under CI=true; .ci/run installs it")
        pytest.skip("install Debian's chromium to run the browser check; .ci/run installs it")
    p = _Page(binary, tmp_path / "profile")
    yield p
    p.close()


def test_browser_scrubbing_the_timeline_moves_the_robot(replay, viewer, page):
    scene = viewer.scene
    page.call("Page.navigate", url=viewer.url)
    page.wait_for("document.body.innerText.includes('t = 0.00 s (step 1 of 666)')")
    assert len(viewer.server.get_clients()) == 1
    # the page holds the panel and the timeline; the server's scene (sent to the client on connect)
    # holds the robot and the target
    assert page.js("document.querySelectorAll('[role=slider]').length") == 1
    assert page.js("document.querySelector('[role=slider]').getAttribute('aria-valuemax')") == "665"
    assert len(scene.body_nodes) == 14 and scene.target_nodes["unseen"].visible
    view = np.s_[:, 330:840]   # the 3D view: right of the "software WebGL" notice, left of the panel
    # the scene is drawn (measured 0.062; a blank canvas is 0, one captured too early 0.0073)
    before = page.screenshot_when(lambda image: float(image[view].std()) > 0.02)
    assert float(before[view].std()) > 0.02

    page.js("document.querySelector('[role=slider]').focus()")
    page.key("End", 35)   # the slider's keyboard control: to the last frame, as a user would
    deadline = time.monotonic() + 30
    while scene.frame != 665 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert scene.frame == 665, scene.frame   # the page's input reached the server's scene
    page.wait_for("document.body.innerText.includes('t = 19.95 s (step 666 of 666)')")
    fk = _fk_bodies(replay.robot, replay.q[665])
    for node, M in zip(scene.body_nodes, fk, strict=True):   # measured 0.0 apart, as above
        np.testing.assert_allclose(node.position, M.translation, atol=1e-12)
    np.testing.assert_allclose(scene.camera_node.position, replay.signals["p_e"][665], atol=1e-12)

    page.key("Home", 36)   # and back to the start
    page.wait_for("document.body.innerText.includes('t = 0.00 s (step 1 of 666)')")
    assert scene.frame == 0
    page.key("End", 35)
    page.wait_for("document.body.innerText.includes('t = 19.95 s')")

    def changed_pixels(image):
        return np.abs(image[view] - before[view]).max(axis=2) > 0.1

    changed = changed_pixels(page.screenshot_when(lambda image: changed_pixels(image).mean() > 0.005))
    # the drawn robot moved (and the coverage grew): measured 3.9 % of the view's pixels changed
    assert changed.mean() > 0.005, changed.mean()


def test_browser_opens_the_recording_from_disk(replay, page, tmp_path):
    path = write_recording(replay, tmp_path / RECORDING_NAME, max_frames=50)
    page.call("Page.navigate", url=path.resolve().as_uri())
    # viser's playback bar: a slider over the recording's duration (the 19.95 s run at real time)
    value = page.wait_for("(s => s && s.getAttribute('aria-valuemax'))(document.querySelector('[role=slider]'))")
    assert float(value) == pytest.approx(19.95, abs=1e-9)
    image = page.screenshot_when(lambda image: float(image.std()) > 0.02)
    assert float(image.std()) > 0.02   # drawn, not blank (measured 0.045)


def test_recording_names_the_mission_time_beside_the_playback_bar(replay, page, tmp_path, monkeypatch):
    """A run longer than its recording plays: viser's bar counts playback seconds, so the page
    gives the mission time of the frame shown beside it and says which clock is which, and the
    readout label the recording carries gives the same mission time."""
    from breve.viewer import app
    from breve.viewer.scene import ReplayScene

    monkeypatch.setattr(app, "RECORDING_SECONDS", 5.0)   # the 19.95 s run in 5 s: 3.99 mission s per bar s
    path = write_recording(replay, tmp_path / RECORDING_NAME, max_frames=50)
    rate = 19.95 / 5.0
    shown = app.recording_frames(replay, 50)   # indices into replay.frames
    t_shown = replay.t[replay.frames[shown]]
    page.call("Page.navigate", url=path.resolve().as_uri())
    bar_max = page.wait_for("(s => s && s.getAttribute('aria-valuemax'))(document.querySelector('[role=slider]'))")
    assert float(bar_max) == pytest.approx(5.0, abs=1e-9)   # the bar: playback seconds (the run is 19.95 s)
    clock = "document.getElementById('breve-mission-clock')"
    page.wait_for(f"(e => e && e.textContent)({clock})")
    page.js("document.querySelector('svg.tabler-icon-player-pause-filled').closest('button').click()")

    server = app._server("127.0.0.1", _free_port())
    try:
        scene = ReplayScene(server, replay, gui=False, readout_label=True, playback_rate=rate)
        for typed in ("2.5", "4.9"):   # the bar's time field, as a user types into it
            page.js("(i => { i.focus(); i.select(); })(document.querySelector('input[type=text]'))")
            page.call("Input.insertText", text=typed)
            text = page.wait_for(f"(e => e.textContent.includes('playback bar {typed} s') && e.textContent)({clock})")
            match = re.fullmatch(r"mission t = ([0-9.]+) s · playback bar ([0-9.]+) s "
                                 r"\(1 s of playback = 3\.99 s of mission\)", text)
            assert match, text
            assert page.js("document.querySelector('input[type=text]').value") == match[2] == typed
            # the frame on show at that playback time: the last whose playback time has come
            i = int(np.searchsorted((t_shown - t_shown[0]) / rate, float(typed), side="right")) - 1
            # measured 9.78 s and 19.53 s; 0.005: the caption's two decimals
            assert float(match[1]) == pytest.approx(t_shown[i], abs=0.005), (text, t_shown[i])
            # the recording's readout label at that frame says the same mission time, and its bar time
            scene.show(int(shown[i]))
            label = scene.readout_label.text.splitlines()
            assert label[0].startswith(f"mission t = {match[1]} s (step ")
            assert label[1] == f"playback bar {t_shown[i] / rate:.1f} s (1 s of playback = 3.99 s of mission)"
    finally:
        server.stop()


def test_coverage_still_colours_the_target_as_the_viewer_does(replay, tmp_path):
    """After 20 s the satellite is 11.6 % seen: the picture holds the viewer's unseen grey and its
    amber/green (each shaded, so compared by hue, not value), and nothing else but the white
    background."""
    from matplotlib.image import imread

    from breve.viewer.still import coverage_still

    path = coverage_still(replay, tmp_path / "still.png")
    image = imread(path)[..., :3]
    drawn = image[image.min(axis=2) < 0.97]                     # not the white background
    grey = np.ptp(drawn, axis=1) < 0.06                          # R = G = B within shading's rounding
    amber = (drawn[:, 0] - drawn[:, 2] > 0.3) & (drawn[:, 0] > drawn[:, 1])
    green = (drawn[:, 1] - drawn[:, 0] > 0.2) & (drawn[:, 1] > drawn[:, 2])
    # measured: grey 0.834, amber 0.004, green 0.149 of the drawn pixels
    assert grey.mean() > 0.5 and (amber | green).mean() > 0.05, (grey.mean(), amber.mean(), green.mean())
    with pytest.raises(ValueError, match="no inspection"):
        coverage_still(dataclasses.replace(replay, faces=None), tmp_path / "none.png")
