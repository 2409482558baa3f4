"""Make the bundled example models: the reference prototype's test parts.

    python examples/make_examples.py

- ``cuboid.stl``: the hand-sized cuboid of the single-robot experiment, a
  100 mm x 60 mm x 30 mm box shell with 2 mm walls (two 1 mm beads), open at
  top and bottom as the prototype printed walls only.
- ``sword.stl``: the 800 mm x 300 mm sword outline of the two-robot experiment
  with its corners (tip, cross-guard, grip), as a 2 mm wall 20 mm tall.
- ``rectangle.stl``: a 400 mm x 300 mm rectangle, a 2 mm wall one layer
  (0.4 mm) tall: the rectangular trajectory of the paper's trajectory and
  control accuracy experiment, for ``trajectory_experiment.py``.

All are written as binary STL; the script is deterministic.
"""

from pathlib import Path

import shapely
import trimesh
from shapely.geometry import Polygon, box

HERE = Path(__file__).resolve().parent
WALL = 2.0


def shell(outline: Polygon, height: float) -> trimesh.Trimesh:
    """A wall of thickness WALL inside ``outline``, extruded to ``height``."""
    ring = outline.difference(shapely.buffer(outline, -WALL, join_style="mitre"))
    return trimesh.creation.extrude_polygon(ring, height)


def sword_outline() -> Polygon:
    """Blade with a pointed tip, cross-guard and grip: 800 mm x 300 mm.

    The grip ends without a flared pommel: beside a pommel the corner between
    it and the grip would leave no room for a robot's base (radius about
    120 mm with its clearance) so near the guard.
    """
    blade = Polygon([(-100, -40), (340, -40), (400, 0), (340, 40), (-100, 40)])
    guard = box(-130, -150, -100, 150)
    grip = box(-400, -25, -130, 25)
    return shapely.union_all([blade, guard, grip]).normalize()


def main() -> None:
    shell(box(-50, -30, 50, 30), 30.0).export(HERE / "cuboid.stl")
    shell(sword_outline(), 20.0).export(HERE / "sword.stl")
    shell(box(-200, -150, 200, 150), 0.4).export(HERE / "rectangle.stl")


if __name__ == "__main__":
    main()
