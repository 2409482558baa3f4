"""Tolerances and sampling densities: every one named here, with its unit and why it has its value.

Stages compare floating-point geometry against these instead of bare
literals, so that "the same point" or "no turn" means one thing everywhere.
Profile keys (what a user tunes) live in :mod:`mslice.profile`; tunables of
one algorithm (how a planner searches) stay beside that algorithm.
"""

from __future__ import annotations

import math

# Tolerances ------------------------------------------------------------------------------------------------------

SAME_POINT = 1e-9
"""mm. Points closer than this are one point, lengths shorter are none: float64 coordinates of a part a few metres
across carry about 1e-13 mm of rounding, far below it, and no wall is a nanometre long."""

NO_TURN = 1e-9
"""rad. A heading or arm change smaller than this needs no move: over a 200 mm reach it swings the nozzle by
0.2 nm."""

STRAIGHT_TURN = 1e-6
"""rad. A vertex turning less than this turns neither way (a seam point on a chord, say): the slicer's own
rounding to 1 nm on walls of a few mm bends edges by up to about 1e-7 rad."""

SHORTEST_PIECE = 1e-6
"""mm. A piece of wall shorter than this is not laid as a move of its own (an overprint of nothing, sweeps that
meet): it would be a move of a micron, which no base can drive."""

SAME_TIME = 1e-9
"""s. Instants closer than this are one instant on the shared clock: a tick is 0.02 s, clocks of a day's print
carry about 1e-11 s of rounding."""

DIVISOR_FLOOR = 1e-300
"""Smallest divisor where a quantity and the one it is divided by vanish together (a zero-length segment): keeps
the quotient finite and zero, not NaN."""

RATE_FLOOR = 1e-12
"""Rates (per unit of a move's parameter) below this are zero: such a quantity does not move, so its limit does
not bind."""

CHECK_SLACK = 1e-6
"""Relative or absolute (mm, rad, s as the quantity has it) slack with which the checker and the scheduler call a
limit or a distance kept: above the rounding of the schedule's own arithmetic, far below anything physical."""

FLOOR_GUARD = 1e-9
"""Share of one step by which a count is nudged before it is floored or rounded, so that a quotient meant to land
on a whole (or half) number counts as meant despite the last bit of its division."""

FLAT_VOLUME = 1e-9
"""Share of its bounding cube's volume below which a closed surface encloses nothing (flat, or folded onto
itself): a real part's volume is a fair share of that cube's."""

AREA_FLOOR = 1e-6
"""mm^2. A piece of an inset region smaller than this is a sliver of the offset, not wall."""

HOMOGRAPHY_RANK = 1e-9
"""Share of the largest singular value below which the corner equations leave a homography undetermined (three
corners on a line)."""

CORNER_FIT = 1e-6
"""Share of the image's size by which a fitted homography may miss an image corner and still be the projection."""

SINGULAR = 1e-12
"""Determinant (or cross product) below which a matrix counts as singular, or two directions as parallel: floor
millimetres to pixels scale by about 0.3 px/mm, so a real projector's homography is far above it, as are the
controller's normal equations over a few dots and two bead edges that truly cross."""

SPAN_FLOOR = 1e-12
"""mm or s. Floor under a length or a time span that divides where it may be zero (a bead's degenerate tangent,
two samples at one stamp): keeps the quotient finite, and no real span comes near it."""

ANGLE_BISECTION = 1e-12
"""rad. Width to which a bisection over an angle narrows an event (the arm crossing a line of sight): a
picometre over a metre's reach."""

LARGEST_VALUE = 1e7
"""Largest magnitude of any number read from a job directory (mm, s, rad, mm/s): 10 km, 115 days, a million
turns. Nothing real comes near it, and squares of it stay far from overflowing."""

# The checker's tolerances: how closely a plan must keep each invariant ------------------------------------------

NOZZLE_AGREEMENT = 1e-4
"""mm. How far a schedule's nozzle columns may be from where its base pose and arm angle put the nozzle: the
columns are written to 1e-5 mm and the angles to 1e-7 rad, which over a 200 mm reach is 2e-5 mm."""

CHECK_FLOOR = 1e-9
"""Absolute slack (in the quantity's own unit) with which the checker calls a value zero: a limit kept at zero,
filament fed while not printing."""

SIDEWAYS_SLACK = 0.01
"""mm/s. Speed across its heading the base may show between samples: a differential drive has none, and the
finite difference of a turning base's samples shows about 1e-3 mm/s."""

FILAMENT_SHARE = 0.005
"""Share of the design's filament by which a plan's total may differ: trapezoids over 50 Hz samples of a print
of several kilometres of filament sum to well within it."""

FEED_SHARE = 0.01
"""Share by which the filament fed between two samples may differ from the nozzle travel times the bead's
filament per mm."""

FEED_SLACK = 1e-4
"""mm of filament by which the feed between two samples may differ from that absolutely (a sample apart)."""

TRAPEZOID_ALLOWANCE = 5.0
"""Multiple of jerk * dt^3 / 12 (the most trapezoids of feed and chords of the path can differ by in a sample
interval) that the feed check allows."""

PATTERN_PIXEL_SLACK = 0.5
"""px. How far a pattern track may be from its schedule's pose mapped through the homography: the track is written
to 1e-4 px, and half a pixel is what the projector can show."""

PATTERN_FLOOR_SLACK = 0.01
"""mm. How far a pattern track's floor position may be from where its schedule's pose puts the pattern: both are
written to 1e-4 mm, and a pixel of the prototype's projector covers 3 mm."""

PATTERN_HEADING_SLACK = 1e-3
"""rad. How far a pattern track's heading may be from its schedule's."""

# Sampling --------------------------------------------------------------------------------------------------------

HEADING_GRID = 257
"""Points on which a blended print line tabulates its heading, to unwrap it through cusps: 2^8 + 1, so that a
heading swinging by up to pi over the line moves less than 0.7 deg between neighbours."""

CLEARANCE_SAMPLES = 48
"""Points along a piece of wall at which the base is checked against printed material while choosing arm
directions; the checker then verifies every sample of the schedule."""

ARC_CLEARANCE_SAMPLES = 64
"""Points along a fitted arc at which its base is checked against printed material."""

TURN_CHECK_STEP = math.radians(2.0)
"""rad (2 deg). Step at which a turn is checked while planning: the base of an arm sweeping round a vertex against
printed material, the pattern dots of a pivoting base against the image's edge. Fine enough that a choice rarely
misses a graze between steps; the checker then verifies every sample and frame of the result."""

TURNING_SAMPLES = 65
"""Points along a print move at which its heading is read to count how far it turns, when choosing how to start
a path (a blend over a short wall can swing the heading round)."""

PHI_SPAN_SAMPLES = 9
"""Points of each move at which the arm angle is read to find the range a loop needs."""

RATE_GRID = 33
"""Points at which a print line's rates are read for its speed limits (its rates vary smoothly along it)."""

SEGMENT_GRID = 9
"""Points at which each speed-planning segment's rates are read for its limits."""

PROFILE_CHECK_STEP = 0.005
"""s. Time step of the fine grid on which a segmented speed profile is verified against the limits."""

PROFILE_CHECK_POINTS = 401
"""Least number of points of that grid, for very short moves."""

LIMIT_MARGIN = 0.97
"""Share of a limit a verified speed profile may reach on that grid: the schedule's own samples fall elsewhere
than the grid, and jerk-limited profiles peak between samples by less than 3 %."""

PLAN_SHARE = 0.95
"""Share of the robot's limits (not the nozzle's speed cap) to which a blended print line's segments are planned:
under LIMIT_MARGIN, because where rates vary along u the profile's base and turn rates peak a little above what
its segments' bounds allow (by 0.3-1 % on the sword's guard), and a profile at its very limits would be slowed."""

SLOWDOWN = 0.8
"""Factor by which the limits of a speed profile's segments shrink at each try, where it broke a limit on the grid."""

SLOWDOWN_TRIES = 12
"""Tries of SLOWDOWN before speed planning gives up: 0.8^12 is under 7 % of the first speed, where a limit breaks
on every try."""

PRINTED_STEP = 5.0
"""mm. Spacing of the nozzle positions along a block's printing moves from which the scheduler finds which blocks
print on others' walls of the layer below: the chords between them bend from a wall of 100 mm radius by 0.03 mm,
and the shapes compared are grown by a bead width."""

APART_SAMPLES = 200
"""Instants of a pass at which the partition places the robots sharing an island, to see whether they keep apart."""

PIXEL_SIZE_GRID = 9
"""Points per side of the grid over the image at which a pixel's floor size is measured."""

RATE_STEP = 1e-4
"""Share of a print line's length over which its turn rate is taken as a central difference."""
