"""``breve view``: a 3D replay of a run directory in the web browser (viser).

Typical use::

    replay = load_replay("runs/inspection-...")     # robot, target, per-face coverage from the run
    viewer = start_viewer(replay, port=8080)        # serves viewer.url
    serve_forever(viewer)                           # playback clock until Ctrl-C
    write_recording(replay)                         # RUN_DIR/replay.html, opens without a server

Modules: :mod:`~breve.viewer.replay` (reading and rebuilding), :mod:`~breve.viewer.facecoverage`
(per-triangle coverage from the logged poses), :mod:`~breve.viewer.bodies` (the drawn robot and
its forward kinematics), :mod:`~breve.viewer.scene` (the viser scene and panel),
:mod:`~breve.viewer.app` (serving and recording).
"""

from breve.viewer.app import RECORDING_NAME, Viewer, serve_forever, start_viewer, write_recording
from breve.viewer.facecoverage import FaceCoverage, recompute_face_coverage
from breve.viewer.replay import Replay, frame_steps, load_replay
from breve.viewer.scene import ReplayScene

__all__ = [
    "RECORDING_NAME",
    "FaceCoverage",
    "Replay",
    "ReplayScene",
    "Viewer",
    "frame_steps",
    "load_replay",
    "recompute_face_coverage",
    "serve_forever",
    "start_viewer",
    "write_recording",
]
