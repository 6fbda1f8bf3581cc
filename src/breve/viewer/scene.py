"""The replay drawn in a viser scene: static geometry once, then one frame at a time.

Scene tree (names are stable; the tests and the recording rely on them):

* ``/target/unseen``, ``/target/once``, ``/target/twice``: the target mesh split by per-triangle
  coverage at the shown step (grey, amber, green; pale grey ``/target/hidden`` for what no camera
  on the mission's band can see and the run has not seen); a run without inspection has ``/target/mesh``;
* ``/robot/<body>``: the bus box, the link capsules and the camera sphere
  (:mod:`breve.viewer.bodies`), placed by forward kinematics of the logged ``q``;
* ``/camera``: the camera frame (OpenCV axes) with ``/camera/frustum``, the field of view drawn
  out to the first surface hit on the optical axis (clipped to the camera's depth band);
* ``/paths/helix`` (reference helix, the CoM reference path), ``/paths/com`` (logged CoM path),
  ``/markers/p_c`` and ``/markers/p_cd`` (CoM and its reference at the shown step);
* ``/keep_out/line`` and ``/keep_out/label``: the nearest body's closest points on it and on the
  target, and the logged distance, when the run logs ``keep_out_distance``;
* ``/readout`` (only with ``readout_label=True``, for the standalone recording, which carries no
  GUI): the numbers of the side panel as a label in the scene.

World frame: the run's orbit frame, target at the origin, positions [m].
"""

from __future__ import annotations

import math
import threading

import numpy as np

from breve.viewer.bodies import ClosestPoints, RobotPoser, wxyz
from breve.viewer.replay import Replay

GREY, AMBER, GREEN = (105, 105, 115), (240, 170, 30), (40, 170, 70)
#: Triangles no camera on the mission's band can see (breve.inspection.visibility): greyed out,
#: paler than the unseen grey, so what is left to inspect stands out.
HIDDEN_GREY = (200, 200, 205)
#: The target's nodes, in the order of FaceCoverage.shown_state's values, and their colours.
SHOWN_STATES = ("unseen", "once", "twice", "hidden")
STATE_COLOURS = (GREY, AMBER, GREEN, HIDDEN_GREY)
BUS_COLOUR, LINK_COLOUR, CAMERA_COLOUR = (70, 110, 200), (200, 200, 210), (30, 30, 30)
HELIX_COLOUR, COM_COLOUR, REF_COLOUR, KEEP_OUT_COLOUR = (120, 170, 230), (230, 110, 40), (40, 160, 230), (220, 40, 40)
#: Depth the frustum is drawn to when the optical axis misses the target [m].
FRUSTUM_MISS_DEPTH = 0.5
#: Speeds offered for playback: simulated seconds per wall-clock second.
SPEEDS = ("1", "5", "10", "30", "100")


def playback_line(playback_s: float, rate: float) -> str:
    """The readout's line on a recording's playback bar: ``playback bar 35.2 s (1 s of playback
    = 10.9 s of mission)``."""
    return f"playback bar {playback_s:.1f} s (1 s of playback = {rate:.3g} s of mission)"


def _segments(points: np.ndarray) -> np.ndarray:
    """(N-1, 2, 3) consecutive segments of a (N, 3) polyline."""
    p = np.asarray(points, dtype=float)
    return np.stack([p[:-1], p[1:]], axis=1)


def _fmt(value, fmt: str, unit: str = "") -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:{fmt}}{unit}"


class ReplayScene:
    """A :class:`~breve.viewer.replay.Replay` drawn on a ``viser.ViserServer``.

    Args:
        server: the viser server (its ``scene`` and, with ``gui=True``, its ``gui``).
        replay: what to show.
        gui: add the side panel (play, pause, frame slider, speed, readout).
        readout_label: also draw the readout as a scene label (for the recording, which has no GUI).
        playback_rate: in a recording, mission seconds per second of viser's playback bar (the
            bar counts playback seconds from the first frame): the readout then also gives the
            bar's time of each frame, so that the bar's seconds and the readout's mission time
            are not read as one clock.

    Attributes:
        frame: index (into ``replay.frames``) of the frame shown.
        playing: whether :meth:`tick` advances the frame.
        speed: playback speed, simulated seconds per wall-clock second.
    """

    def __init__(self, server, replay: Replay, gui: bool = True, readout_label: bool = False,
                 playback_rate: float | None = None):
        self.server = server
        self.replay = replay
        self.playback_rate = playback_rate
        self.poser = RobotPoser(replay.robot)
        self.frame = -1
        self.playing = False
        self.speed = float(SPEEDS[1])
        self._sim_time = 0.0
        self._lock = threading.RLock()   # GUI callbacks run on viser's threads, tick() on the caller's
        self._face_state = None
        self._closest = ClosestPoints(replay.target.mesh) if "keep_out_body" in replay.signals else None
        self._build_static(readout_label)
        self.gui = self._build_gui() if gui else None
        self.show(0)

    # ---- static geometry ------------------------------------------------------------------------

    def _build_static(self, readout_label: bool) -> None:
        scene, r = self.server.scene, self.replay
        scene.set_up_direction("+z")
        R = float(np.abs(r.helix_W).max()) if len(r.helix_W) else r.target.bounding_radius
        cam = self.server.initial_camera   # the whole orbit in view, from above the +x/-y quadrant
        cam.position, cam.look_at, cam.up = (1.7 * R, -1.7 * R, 1.1 * R), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
        mesh = r.target.mesh
        self._V = np.asarray(mesh.vertices, dtype=np.float32)
        self._F = np.asarray(mesh.faces, dtype=np.uint32)
        if r.faces is None:
            self.target_nodes = {"mesh": scene.add_mesh_simple("/target/mesh", self._V, self._F, color=GREY,
                                                               side="double")}
        else:
            self.target_nodes = {name: scene.add_mesh_simple(f"/target/{name}", self._V, self._F[:1], color=c,
                                                             side="double", visible=False)
                                 for name, c in zip(SHOWN_STATES, STATE_COLOURS, strict=True)}
        self.body_nodes = []
        for m in self.poser.meshes:
            colour = BUS_COLOUR if m.name == "bus" else CAMERA_COLOUR if m.name == "camera" else LINK_COLOUR
            self.body_nodes.append(scene.add_mesh_simple(f"/robot/{m.name.replace(':', '_')}", m.vertices,
                                                         m.faces, color=colour))
        self.camera_node = scene.add_frame("/camera", axes_length=0.06, axes_radius=0.004)
        cam = r.spec.inspection.camera
        self._tan = (math.tan(math.radians(cam.h_fov_deg) / 2), math.tan(math.radians(cam.v_fov_deg) / 2))
        self._depth_band = (float(cam.near), float(cam.far))
        self.frustum_node = scene.add_line_segments("/camera/frustum", self._frustum(FRUSTUM_MISS_DEPTH),
                                                    CAMERA_COLOUR, thickness=0.004)
        scene.add_line_segments("/paths/helix", _segments(r.helix_W), HELIX_COLOUR, thickness=0.006)
        if "p_c" in r.signals:
            scene.add_line_segments("/paths/com", _segments(r.signals["p_c"][r.frames]), COM_COLOUR, thickness=0.01)
            self.com_marker = scene.add_icosphere("/markers/p_c", radius=0.03, color=COM_COLOUR)
        else:
            self.com_marker = None
        self.ref_marker = (scene.add_icosphere("/markers/p_cd", radius=0.03, color=REF_COLOUR)
                           if "p_cd" in r.signals else None)
        if self._closest is not None:
            self.keep_out_line = scene.add_line_segments("/keep_out/line", np.zeros((1, 2, 3)), KEEP_OUT_COLOUR,
                                                         thickness=0.008)
            self.keep_out_label = scene.add_label("/keep_out/label", "", font_screen_scale=0.8)
        self.readout_label = (scene.add_label("/readout", "", position=(-R, R, R),   # beside the orbit, not on it
                                              font_screen_scale=0.9) if readout_label else None)

    def _frustum(self, depth: float) -> np.ndarray:
        """(8, 2, 3) frustum edges in the camera frame (OpenCV: +z optical axis, +x right, +y down)
        out to ``depth`` [m]: four rays from the optical centre and the rectangle at ``depth``."""
        x, y = self._tan[0] * depth, self._tan[1] * depth
        corners = np.array([[-x, -y, depth], [x, -y, depth], [x, y, depth], [-x, y, depth]])
        rays = np.stack([np.zeros((4, 3)), corners], axis=1)
        rim = np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)
        return np.concatenate([rays, rim])

    # ---- GUI --------------------------------------------------------------------------------------

    def _build_gui(self):
        gui, r = self.server.gui, self.replay
        with gui.add_folder("Playback"):
            play = gui.add_button("Play")
            pause = gui.add_button("Pause")
            slider = gui.add_slider("frame", min=0, max=max(len(r.frames) - 1, 1), step=1, initial_value=0,
                                    hint="Scrub the run: one frame per shown step (the readout gives t)")
            speed = gui.add_dropdown("speed [sim s / s]", SPEEDS, initial_value=SPEEDS[1])
        readout = gui.add_markdown("")

        @play.on_click
        def _(_event) -> None:
            with self._lock:
                if self.frame >= len(r.frames) - 1:   # at the end: play again from the start
                    self.show(0)
                self._sim_time = float(r.t[r.frames[self.frame]])
                self.playing = True

        @pause.on_click
        def _(_event) -> None:
            self.playing = False

        @slider.on_update
        def _(_event) -> None:
            with self._lock:
                frame = int(slider.value)
                if frame != self.frame:
                    self._sim_time = float(r.t[r.frames[frame]])
                    self.show(frame)

        @speed.on_update
        def _(_event) -> None:
            self.speed = float(speed.value)

        self.slider, self.readout = slider, readout
        return {"play": play, "pause": pause, "slider": slider, "speed": speed, "readout": readout}

    # ---- per frame --------------------------------------------------------------------------------

    def readout_lines(self, frame: int) -> list[str]:
        """The numbers shown beside the scene at ``frame`` (units in each line)."""
        r = self.replay
        k = int(r.frames[frame])
        s = r.signals

        def at(name):
            return float(s[name][k]) if name in s else None

        lines = [f"mission t = {r.t[k]:.2f} s (step {k + 1} of {r.n_steps}), run {r.status}"]
        if self.playback_rate:
            lines.append(playback_line(self.playback_time(frame), self.playback_rate))
        if r.error:
            lines.append(f"stopped: {r.error.get('message', r.error)}")
        pe = at("pe_err")
        lines.append(f"camera position error: {_fmt(None if pe is None else pe * 1e3, '.2f', ' mm')}")
        lines.append(f"CoM position error: {_fmt(None if at('pc_err') is None else at('pc_err') * 1e3, '.2f', ' mm')}")
        lines.append(f"bus / camera pointing error: {_fmt(at('z_b_err_deg'), '.3f')} / "
                     f"{_fmt(at('z_e_err_deg'), '.3f', ' deg')}")
        if "coverage" in s:
            lines.append(f"coverage once / twice (logged): {_fmt(100 * at('coverage'), '.1f')} / "
                         f"{_fmt(100 * at('coverage_twice'), '.1f', ' %')}")
        if "coverage_visible" in s:
            lines.append(f"coverage of the visible area (logged, gated): {_fmt(100 * at('coverage_visible'), '.1f', ' %')}")
        if r.faces is not None:
            once, twice = r.faces.coverage(k)
            lines.append(f"coverage once / twice (per face, recomputed): {100 * once:.1f} / {100 * twice:.1f} %")
        if "keep_out_distance" in s:
            body = int(s["keep_out_body"][k]) if "keep_out_body" in s else -1
            name = self.poser.meshes[body].name if 0 <= body < len(self.poser.meshes) else "?"
            lines.append(f"keep-out distance: {_fmt(at('keep_out_distance'), '.3f', ' m')} ({name})")
        if "progress" in s:
            lines.append(f"orbit progress: {_fmt(100 * at('progress'), '.1f', ' %')}")
        return lines

    def playback_time(self, frame: int) -> float:
        """Where ``frame`` sits on a recording's playback bar [s]: its mission time since the
        first frame over ``playback_rate``."""
        r = self.replay
        return float(r.t[r.frames[frame]] - r.t[r.frames[0]]) / float(self.playback_rate or 1.0)

    def show(self, frame: int) -> None:
        """Draw frame ``frame`` (index into ``replay.frames``; clipped to the valid range)."""
        with self._lock:
            r = self.replay
            frame = int(min(max(frame, 0), len(r.frames) - 1))
            if frame == self.frame:
                return
            k = int(r.frames[frame])
            pose = self.poser.pose(r.q[k])
            self.frame = frame   # before the slider is set: its callback then sees nothing to do
            with self.server.atomic():
                for node, M in zip(self.body_nodes, pose.bodies, strict=True):
                    node.position, node.wxyz = M.translation, wxyz(M.rotation)
                self.camera_node.position, self.camera_node.wxyz = pose.camera.translation, wxyz(pose.camera.rotation)
                self.frustum_node.points = self._frustum(self._frustum_depth(pose.camera))
                self._show_coverage(k)
                s = r.signals
                if self.com_marker is not None:
                    self.com_marker.position = s["p_c"][k]
                if self.ref_marker is not None:
                    self.ref_marker.position = s["p_cd"][k]
                if self._closest is not None:
                    self._show_keep_out(k, pose)
                lines = self.readout_lines(frame)
                if self.readout_label is not None:
                    self.readout_label.text = "\n".join(lines)
                if self.gui is not None:
                    self.readout.content = "\n".join(f"- {line}" for line in lines)
                    if int(self.slider.value) != frame:
                        self.slider.value = frame

    def _frustum_depth(self, camera) -> float:
        origin = camera.translation
        axis = camera.rotation[:, 2]
        _, t = self.replay.target.ray_caster.first_hit(origin, axis[None, :])
        near, far = self._depth_band
        return float(np.clip(t[0], near, far)) if np.isfinite(t[0]) else FRUSTUM_MISS_DEPTH

    def _show_coverage(self, k: int) -> None:
        faces = self.replay.faces
        if faces is None:
            return
        state = faces.shown_state(k)
        if self._face_state is not None and np.array_equal(state, self._face_state):
            return
        for value, name in enumerate(SHOWN_STATES):
            node = self.target_nodes[name]
            sel = self._F[state == value]
            if len(sel):
                node.faces = sel
            node.visible = bool(len(sel))
        self._face_state = state

    def _show_keep_out(self, k: int, pose) -> None:
        s = self.replay.signals
        body = int(s["keep_out_body"][k])
        if not 0 <= body < len(self.poser.meshes):
            self.keep_out_line.visible = self.keep_out_label.visible = False
            return
        _, p_body, p_target = self._closest.between(self.poser.meshes[body].primitive, pose.bodies[body])
        self.keep_out_line.points = np.stack([p_body, p_target])[None]
        self.keep_out_label.position = 0.5 * (p_body + p_target)
        self.keep_out_label.text = f"keep-out {float(s['keep_out_distance'][k]):.3f} m"
        self.keep_out_line.visible = self.keep_out_label.visible = True

    def tick(self, wall_dt: float) -> None:
        """Advance playback by ``wall_dt`` [s] of wall-clock time (``speed`` simulated seconds per
        second) when playing; stops at the last frame."""
        with self._lock:
            if not self.playing:
                return
            r = self.replay
            self._sim_time += self.speed * wall_dt
            frame = r.frame_of_time(self._sim_time)
            if self._sim_time >= float(r.t[r.frames[-1]]):
                frame, self.playing = len(r.frames) - 1, False
            self.show(frame)
