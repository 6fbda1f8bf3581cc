"""Write ``box_cylinder.stl`` and ``box_cylinder.obj``: a target made the way a new user makes one.

A 1.2 x 0.8 x 0.8 box with a cylinder (radius 0.2, length 1.6) pushed halfway into one face,
concatenated with trimesh (no boolean union: the cylinder's inner half and the face it enters
overlap, as in a quick model), in metres, centred near the origin. Run from this directory:
``python make_box_cylinder.py``.
"""

from pathlib import Path

import trimesh

HERE = Path(__file__).resolve().parent


def box_cylinder() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(1.2, 0.8, 0.8))
    cylinder = trimesh.creation.cylinder(radius=0.2, height=1.6, sections=48)
    cylinder.apply_transform(trimesh.transformations.rotation_matrix(1.5707963267948966, [0, 1, 0]))
    cylinder.apply_translation([0.6, 0.0, 0.0])   # half of it inside the box
    return trimesh.util.concatenate([box, cylinder])


if __name__ == "__main__":
    mesh = box_cylinder()
    mesh.export(HERE / "box_cylinder.stl")
    mesh.export(HERE / "box_cylinder.obj")
