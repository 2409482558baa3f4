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
- ``pavilion.stl``: the room-scale example, the wall of a 2.4 m x 1.2 m
  pavilion with corners rounded at 300 mm, 2 mm thick and 10 mm tall, for the
  ``room`` profile's four projectors and four robots (``bench/bench_room.py``).
  Its corners are tessellated finely (0.7 deg a facet, the chords within
  0.006 mm of the circle) so that the robots print them as arcs.

All are written as binary STL; the script is deterministic.

``python examples/make_examples.py --parts DIR`` writes instead the shapes a new
user tries a fleet planner on (``PARTS``: a T, a plus sign, a U, a comb, a
six-point star, an E and a 0.8 m ring, each a 2 mm wall 10 mm tall), for
``bench/bench_fleet.py``.
"""

import argparse
import math
from pathlib import Path

import shapely
import trimesh
from shapely.geometry import Point, Polygon, box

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


def pavilion_outline() -> Polygon:
    """A 2.4 m x 1.2 m rectangle with its corners rounded at 300 mm: room scale, across all four of the ``room``
    profile's projectors."""
    return box(-900, -300, 900, 300).buffer(300, quad_segs=128)


def star(points: int = 6, outer: float = 400.0, inner: float = 220.0) -> Polygon:
    """A star of ``points`` tips on a circle of radius ``outer``, its inner corners on one of ``inner``."""
    corners = []
    for k in range(2 * points):
        radius = outer if k % 2 == 0 else inner
        angle = math.pi / 2 + k * math.pi / points
        corners.append((radius * math.cos(angle), radius * math.sin(angle)))
    return Polygon(corners)


PARTS = {
    # A 600 x 100 mm bar on a 100 x 350 mm stem: two inner corners under the bar.
    "T": shapely.union_all([box(-300, 125, 300, 225), box(-50, -225, 50, 125)]),
    # Four arms 120 mm wide, 720 mm across: four plain inner corners.
    "plus": shapely.union_all([box(-360, -60, 360, 60), box(-60, -360, 60, 360)]),
    # A 700 x 500 mm U, arms 100 mm wide: its 500 mm channel takes a base.
    "U": shapely.union_all([box(-350, -250, 350, -150), box(-350, -150, -250, 250), box(250, -150, 350, 250)]),
    # A spine and three teeth 80 mm wide with 320 mm between them.
    "comb": shapely.union_all([box(-440, -250, 440, -170)] + [box(x - 40, -170, x + 40, 250) for x in (-400, 0, 400)]),
    "star": star(),
    # An E whose 100 mm notches no base enters.
    "E": shapely.union_all([box(-200, -250, -100, 250)] + [box(-100, y - 50, 200, y + 50) for y in (-200, 0, 200)]),
    # An L, arms 150 mm wide: one inner corner, the upright's end narrow.
    "L": shapely.union_all([box(-300, -150, 300, 0), box(-300, -150, -150, 200)]),
    # A 500 x 300 mm box.
    "box": box(-250, -150, 250, 150),
    # A ring of 0.8 m outer diameter.
    "ring": Point(0, 0).buffer(400, quad_segs=128),
}
"""Fleet test parts by name: outlines (mm), centred on the origin."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", type=Path, help="write the fleet test parts (PARTS) into this folder instead")
    args = parser.parse_args()
    if args.parts:
        args.parts.mkdir(parents=True, exist_ok=True)
        for name, outline in PARTS.items():
            shell(outline.normalize(), 10.0).export(args.parts / f"{name}.stl")
        return
    shell(box(-50, -30, 50, 30), 30.0).export(HERE / "cuboid.stl")
    shell(sword_outline(), 20.0).export(HERE / "sword.stl")
    shell(box(-200, -150, 200, 150), 0.4).export(HERE / "rectangle.stl")
    shell(pavilion_outline().normalize(), 10.0).export(HERE / "pavilion.stl")


if __name__ == "__main__":
    main()
