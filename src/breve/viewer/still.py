"""A still picture of a run's target coverage, coloured as the viewer colours it.

For documents and reports where a live 3D view cannot go (the README's real-target table): the
target's triangles drawn with Matplotlib's 3D polygons, each in the viewer's colour for its state
at the chosen step (:meth:`~breve.viewer.facecoverage.FaceCoverage.shown_state`: unseen grey,
seen once amber, twice green, pale grey where no camera on the mission's band can see), with the
a fixed light's two-sided Lambert shading so that the shape reads. Matplotlib sorts polygons by depth per polygon, not per pixel, so a crossing
pair of triangles may be drawn in the wrong order; the colours are the viewer's exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from breve.viewer.scene import SHOWN_STATES, STATE_COLOURS


def coverage_still(replay, path: str | Path, step: int | None = None, elev: float = 25.0, azim: float = -50.0,
                   size_in: float = 4.0, dpi: int = 110) -> Path:
    """Write the picture of ``replay``'s target coverage at ``step`` (default: the last) to
    ``path`` (PNG); returns the path.

    Args:
        replay: a :class:`~breve.viewer.replay.Replay` of a run with inspection on.
        elev, azim: the view's elevation and azimuth [deg] (Matplotlib's convention).
        size_in: figure width and height [in]; dpi: its resolution.

    Raises:
        ValueError: the run had no inspection (no coverage to draw).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if replay.faces is None:
        raise ValueError(f"the run {replay.run_dir} has no inspection: no coverage to draw")
    k = replay.n_steps - 1 if step is None else int(step)
    state = replay.faces.shown_state(k)
    palette = np.asarray(STATE_COLOURS, dtype=float) / 255.0
    tri = np.asarray(replay.target.mesh.triangles)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    light = np.array([0.4, -0.6, 0.7]) / np.linalg.norm([0.4, -0.6, 0.7])
    shade = 0.45 + 0.55 * np.abs(normal @ light)   # two-sided: soup meshes' normals point anywhere
    fig = plt.figure(figsize=(size_in, size_in), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(tri, facecolors=palette[state] * shade[:, None], edgecolors="none",
                                         linewidths=0))
    r = 0.6 * float(replay.target.bounding_radius)   # the target fills the frame (its extent reaches the radius)
    ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r, r))
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    counts = {name: int(np.count_nonzero(state == i)) for i, name in enumerate(SHOWN_STATES)}
    ax.set_title(f"{Path(replay.target.name).name}: seen {counts['once'] + counts['twice']}, unseen "
                 f"{counts['unseen']}, hidden {counts['hidden']} triangles", fontsize=7)
    fig.subplots_adjust(0, 0, 1, 0.95)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
