"""Serving a replay in the browser, and writing it as a standalone recording.

* :func:`start_viewer`: a ``viser.ViserServer`` with a :class:`~breve.viewer.scene.ReplayScene` on
  it; returns at once (viser serves from its own threads). :func:`serve_forever` then drives the
  playback clock until Ctrl-C.
* :func:`write_recording`: the same scene played frame by frame into viser's scene serializer and
  saved as one self-contained HTML file (viser's client with the recording inlined): it opens from
  disk in a browser, no server, with viser's own play / pause / scrub bar. The GUI panel is not
  part of a recording, so the readout is drawn into the scene as a label there. Viser's bar
  counts playback seconds (a long run is played faster than real time), so the label gives
  ``mission t`` and the frame's ``playback bar`` time, and a caption above the bar follows it
  with the mission time of the frame on show (``mission t = 383.79 s · playback bar 35.2 s (1 s
  of playback = 10.9 s of mission)``).
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from breve.errors import OutputWriteError
from breve.runlog._atomic import publish_bytes
from breve.viewer.replay import Replay
from breve.viewer.scene import ReplayScene

#: Default HTTP port (viser's own default; the next free one is taken when it is busy).
DEFAULT_PORT = 8080
#: Wall-clock period of the playback clock [s] (a frame at most every 50 ms).
TICK = 0.05
#: Frames in a standalone recording at most (each carries the robot's poses and the coverage
#: change since the last one; 300 keep the reference mission's file near a few MB).
RECORDING_FRAMES = 300
#: A recording plays the whole run in about this long at its own 1x [s] (never slower than real time).
RECORDING_SECONDS = 60.0
#: The standalone recording's default file name, in the run directory (``breve report`` links it).
RECORDING_NAME = "replay.html"


@dataclass
class Viewer:
    """A running viewer: the server, its scene and the URL it serves."""

    server: object
    scene: ReplayScene
    url: str

    def stop(self) -> None:
        with _quiet():
            self.server.stop()


@contextlib.contextmanager
def _quiet():
    """Swallow what viser prints on stdout (its banner on start, a line on stop): ``breve view``
    prints its own URL line, and a recording should print nothing but its path."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _server(host: str, port: int, label: str | None = None):
    import viser

    with _quiet():
        return viser.ViserServer(host=host, port=port, label=label, verbose=False)


def start_viewer(replay: Replay, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> Viewer:
    """Serve ``replay`` on ``host:port`` (the next free port if that one is busy); returns at once."""
    server = _server(host, port, f"breve view: {replay.run_dir.name}")
    scene = ReplayScene(server, replay)
    shown = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
    return Viewer(server, scene, f"http://{shown}:{server.get_port()}")


def serve_forever(viewer: Viewer) -> None:
    """Run the playback clock until KeyboardInterrupt (Ctrl-C), then stop the server."""
    last = time.monotonic()
    try:
        while True:
            time.sleep(TICK)
            now = time.monotonic()
            viewer.scene.tick(now - last)
            last = now
    finally:
        viewer.stop()


def recording_frames(replay: Replay, max_frames: int = RECORDING_FRAMES) -> np.ndarray:
    """(R,) indices into ``replay.frames`` put into a recording: evenly spread, first and last kept."""
    n = len(replay.frames)
    return np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))


def write_recording(replay: Replay, path: str | Path | None = None, max_frames: int = RECORDING_FRAMES,
                    seconds: float | None = None) -> Path:
    """Write the replay as a standalone HTML recording; returns its path.

    Args:
        replay: what to record.
        path: output file (default ``RUN_DIR/replay.html``).
        max_frames: most frames in the recording (:func:`recording_frames`).
        seconds: the whole run plays in about this long at viser's 1x [s] (real time when the
            run is shorter); default :data:`RECORDING_SECONDS`.

    The recording's clock: the run's simulated time since its first frame, divided by ``rate =
    max(1, duration / seconds)``. Viser's playback bar counts those playback seconds, so a long
    run's bar reads less than its mission time; both clocks are therefore named on the page: the
    readout label gives ``mission t`` and the frame's ``playback bar`` time with the rate, and a
    caption above the bar (:data:`CLOCK_ID`) follows the bar with the mission time it stands for.

    Raises:
        OutputWriteError: the file cannot be written (disk full, no permission); no temp file or
            folder created for it is left behind.
    """
    out = Path(path) if path is not None else replay.run_dir / RECORDING_NAME
    # The serializer belongs to a server; this one is bound to loopback and stopped at the end.
    server = _server("127.0.0.1", DEFAULT_PORT + 100)
    try:
        times = replay.t[replay.frames]
        seconds = RECORDING_SECONDS if seconds is None else float(seconds)
        rate = max(1.0, float(times[-1] - times[0]) / seconds)   # simulated s per recording s
        scene = ReplayScene(server, replay, gui=False, readout_label=True, playback_rate=rate)
        serializer = server.get_scene_serializer()   # the scene so far (frame 0), then what follows
        frames = recording_frames(replay, max_frames)
        for prev, frame in zip(frames[:-1], frames[1:], strict=True):
            serializer.insert_sleep(float(times[frame] - times[prev]) / rate)
            scene.show(int(frame))
        html = serializer.as_html()
    finally:
        with _quiet():
            server.stop()
    html = _with_mission_clock(html, [scene.playback_time(int(f)) for f in frames],
                               [float(times[f]) for f in frames], rate)
    _publish(out, html.encode("utf-8"))
    return out


#: The id of the caption a recording shows above viser's playback bar.
CLOCK_ID = "breve-mission-clock"

_CLOCK_SCRIPT = """
(function () {
  var P = %(playback)s, T = %(mission)s, rate = %(rate)s;
  function text() {
    var bar = document.querySelector('[role=slider]');
    var p = bar ? parseFloat(bar.getAttribute('aria-valuenow')) : 0;   // viser's bar, to 0.01 s
    if (!isFinite(p)) p = 0;
    var lo = 0, hi = P.length - 1;   // the last frame shown at playback time p (p is rounded: +0.005)
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (P[mid] <= p + 0.005) lo = mid; else hi = mid - 1; }
    return 'mission t = ' + T[lo].toFixed(2) + ' s \u00b7 playback bar ' + p.toFixed(1) + ' s (1 s of playback = '
      + rate + ' s of mission)';
  }
  function update() {
    var el = document.getElementById('%(id)s');
    if (el) el.textContent = text();
  }
  // whenever the bar moves (playing, scrubbed, typed into), and every 0.2 s in case it is rebuilt
  new MutationObserver(update).observe(document.body, {subtree: true, attributes: true,
                                                       attributeFilter: ['aria-valuenow']});
  window.setInterval(update, 200);
  window.addEventListener('load', update);
})();
"""


def _with_mission_clock(html: str, playback: list[float], mission: list[float], rate: float) -> str:
    """``html`` with a caption above viser's playback bar naming both clocks: the mission time of
    the frame shown and the bar's playback seconds (``mission t = 383.79 s · playback bar 35.2 s
    (1 s of playback = 10.9 s of mission)``), kept in step with the bar by a small script."""
    import json

    script = _CLOCK_SCRIPT % {"playback": json.dumps([round(p, 9) for p in playback]),
                              "mission": json.dumps(mission), "rate": json.dumps(float(f"{rate:.3g}")),
                              "id": CLOCK_ID}
    caption = (f'<div id="{CLOCK_ID}" style="position:fixed;left:0.6em;bottom:3.4em;z-index:1000;'
               "font:12px/1.3 monospace;background:rgba(255,255,255,0.85);color:#222;padding:0.15em 0.5em;"
               'border-radius:4px;pointer-events:none"></div>')
    end = html.rindex("</body>")
    return html[:end] + caption + f"<script>{script}</script>" + html[end:]


def _publish(out: Path, data: bytes) -> None:
    """Write ``out`` atomically (temp, fsync, replace: a reader such as ``breve report`` never
    sees half a file). On failure nothing is left: no temp file, no folder created for it; raises
    OutputWriteError naming the file and what to do."""
    missing = []   # folders mkdir creates, deepest first
    folder = out.parent
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        publish_bytes(out, data)   # removes its temp file if it fails
    except OSError as exc:
        for created in missing:
            try:
                created.rmdir()
            except OSError:
                break
        raise OutputWriteError(f"cannot write the recording ({exc}); nothing of it was left behind: free space "
                               "on that disk or write it elsewhere with --out FILE", str(out)) from exc
