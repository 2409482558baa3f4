"""Travel: from where the robot is to where it prints next, the nozzle lifted, through free floor.

The nozzle lifts (retracting), the base takes a shortest path through free
floor (outside all printed material grown by the base radius and clearance),
and the nozzle lowers again (priming). A robot kind that can slide
(:meth:`~mslice.motion.kinematics.Kinematics.slide`) slides every leg
holding its heading. One that cannot drives each leg, turning in place
between legs; a goal beside the base, to be reached at about its heading,
is sidestepped to (drive, turn a little, drive slanted, turn back) rather
than faced. Every leg is driven forwards or backwards, whichever turns
least while keeping the robot's pattern dots in the projected image.
"""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..constants import ANGLE_BISECTION, NO_TURN, SAME_POINT, SHORTEST_PIECE, TURN_CHECK_STEP
from ..errors import MsliceError
from ..geometry import frame_to_floor, nearest_branch, segment_segment, wrap_angle
from .kinematics import Kinematics
from .move import Move, MoveKind, Pose
from .moves import ArmTurn, Drive, Lift, Pivot
from .path import PrintSettingsForMotion


VISIBILITY_GROWTH = 1.0
"""mm the blocked floor grows by for the corners of the visibility graph, so that legs between them pass clear."""

VISIBILITY_SIMPLIFY = 0.3
"""mm the grown blocked floor may move when simplified, to keep the visibility graph's corners few."""


def free_path(start: np.ndarray, goal: np.ndarray, blocked) -> list[np.ndarray]:
    """Shortest polyline from ``start`` to ``goal`` that stays out of ``blocked`` (a shapely area), both ends included.

    A visibility graph over the corners of ``blocked`` grown by VISIBILITY_GROWTH.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if blocked is None or blocked.is_empty or not LineString([start, goal]).intersects(blocked):
        return [start, goal]
    for point, name in ((start, "start"), (goal, "end")):
        if blocked.contains(Point(point)):
            raise MsliceError(f"travel {name} ({point[0]:.1f}, {point[1]:.1f}) mm lies within the clearance of printed walls")
    grown = shapely.simplify(shapely.buffer(blocked, VISIBILITY_GROWTH, join_style="mitre", mitre_limit=2.0),
                             VISIBILITY_SIMPLIFY)
    corners = np.vstack([np.asarray(r.coords)[:-1] for p in getattr(grown, "geoms", [grown])
                         for r in [p.exterior, *p.interiors]])
    nodes = np.vstack([start, goal, corners])
    count = len(nodes)
    i, j = np.triu_indices(count, k=1)
    segments = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    shapely.prepare(blocked)
    visible = ~shapely.intersects(blocked, segments)
    graph: list[list[tuple[int, float]]] = [[] for _ in range(count)]
    for a, b in zip(i[visible].tolist(), j[visible].tolist()):
        d = float(np.linalg.norm(nodes[a] - nodes[b]))
        graph[a].append((b, d))
        graph[b].append((a, d))
    best = [math.inf] * count
    previous = [-1] * count
    best[0] = 0.0
    queue = [(0.0, 0)]
    while queue:
        d, a = heapq.heappop(queue)
        if a == 1:
            break
        if d > best[a]:
            continue
        for b, w in graph[a]:
            if d + w < best[b]:
                best[b], previous[b] = d + w, a
                heapq.heappush(queue, (d + w, b))
    if math.isinf(best[1]):
        raise MsliceError(
            f"no free path for the base from ({start[0]:.1f}, {start[1]:.1f}) to ({goal[0]:.1f}, {goal[1]:.1f}) mm: "
            "printed walls enclose one of them"
        )
    path, k = [], 1
    while k != -1:
        path.append(nodes[k])
        k = previous[k]
    return path[::-1]


def travel_moves(layer: int, here: Pose, target: Pose, blocked, kin: Kinematics, settings: PrintSettingsForMotion,
                 retract: bool, shade=None) -> list[Move]:
    """Lift (retracting), drive through free floor, turn arm and base into ``target``, lower (priming).

    ``shade`` is where the robot's pattern dots may not go (printed material, grown by a dot's radius): the
    camera would see them displaced on it. Each leg is driven the way that keeps them off it, where one does.
    """
    moves: list[Move] = []
    high = max(here.z, target.z) + settings.z_hop
    retraction = settings.retract_length if retract else 0.0
    if high > here.z:
        moves.append(Lift(layer, here.base, here.theta, here.phi, kin.reach, here.z, high, -retraction))
    theta, phi = here.theta, here.phi
    try:
        path = free_path(here.base, target.base, blocked)
    except MsliceError as exc:
        raise MsliceError(f"layer {layer}: {exc}" if layer >= 0 else f"parking: {exc}") from None
    legs = [(a, b) for a, b in zip(path, path[1:]) if float(np.linalg.norm(b - a)) > SAME_POINT]
    slides = slid(layer, legs, theta, target.theta, phi, high, kin, settings, shade)
    if slides is not None:
        moves += slides
    else:
        theta = _driven(moves, layer, legs, here, target, high, blocked, kin, settings, shade)
    # End exactly on the target's own heading and arm angle, so that both stay continuous.
    if abs(target.theta - theta) > NO_TURN:
        moves.append(Pivot(layer, target.base, theta, target.theta - theta, phi, kin.reach, high, compensate=False,
                           kind=MoveKind.TRAVEL))
        theta = target.theta
    if abs(target.phi - phi) > NO_TURN:
        moves.append(ArmTurn(layer, target.base, theta, phi, target.phi - phi, kin.reach, high))
    if target.z < high:
        moves.append(Lift(layer, target.base, theta, target.phi, kin.reach, high, target.z, retraction))
    return moves


def slid(layer: int, legs, theta: float, last: float, phi: float, z: float, kin: Kinematics,
         settings: PrintSettingsForMotion, shade=None) -> list[Move] | None:
    """The legs slid, heading and arm held, where the robot kind can, the pattern dots stay off ``shade`` and the
    turn to ``last`` at the end keeps them in the image; else None (the legs are then driven)."""
    slides = []
    for a, b in legs:
        move = kin.slide(layer, a, b, theta, phi, z)
        if move is None or not drive_clear(a, b, theta, settings, shade):
            return None
        slides.append(move)
    if legs and not pattern_clear(legs[-1][1], theta, last, settings, shade):
        return None
    return slides


def _driven(moves: list[Move], layer: int, legs, here: Pose, target: Pose, z: float, blocked, kin: Kinematics,
            settings: PrintSettingsForMotion, shade) -> float:
    """Drive the legs along the heading, turning in place to face each (or sidestepping to a goal beside the base);
    the moves go to ``moves``, the heading they end in is returned."""
    theta, phi = here.theta, here.phi
    drives = sidestep(here.base, theta, target.base, target.theta, blocked, settings, shade) if len(legs) == 1 else None
    if drives is None:
        drives, heading = [], theta
        for k, (a, b) in enumerate(legs):
            leg = b - a
            heading = leg_heading(math.atan2(leg[1], leg[0]), heading, a, b, target.theta if k == len(legs) - 1 else None,
                                  settings, shade)
            forward = math.cos(heading) * leg[0] + math.sin(heading) * leg[1] > 0
            drives.append((a, heading, float(np.linalg.norm(leg)) * (1.0 if forward else -1.0)))
    for a, heading, distance in drives:
        if abs(heading - theta) > NO_TURN:
            moves.append(Pivot(layer, a, theta, heading - theta, phi, kin.reach, z, compensate=False, kind=MoveKind.TRAVEL))
            theta = heading
        if abs(distance) > SAME_POINT:
            moves.append(Drive(layer, a, heading, distance, phi, kin.reach, z))
    return theta


MOVE_OVERHEAD = 1.0
"""Time (s) counted for each travel move on top of its length over the top rate: the ramps up and down."""


SIDESTEP_TURNS = np.radians([2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 45.0, 60.0])
"""Headings (off the current one) tried for the slanted leg of a sidestep."""


def sidestep(start: np.ndarray, theta: float, goal: np.ndarray, last: float, blocked,
             settings: PrintSettingsForMotion, shade=None) -> list[tuple[np.ndarray, float, float]] | None:
    """A quicker way than turning to face the goal, where the goal lies beside the base and is to be reached
    with about the same heading (the next pass along a neighbouring wall): drive along the heading, turn by
    one of SIDESTEP_TURNS, drive slanted to the goal, turn to ``last``. Returns the two drives (start point,
    heading, signed distance; the final turn is the caller's); None where facing the goal is as quick.

    A differential-drive base cannot step sideways: facing a goal a millimetre to its side costs two quarter
    turns (a minute at 0.05 rad/s), while a slant of a few degrees costs seconds.
    """
    if not (math.isfinite(settings.drive_speed) and math.isfinite(settings.turn_speed)):
        return None
    offset = goal - start
    c, s = math.cos(theta), math.sin(theta)
    along, across = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]
    if abs(across) < SAME_POINT:
        return None

    def cost(drives, turns):
        return (sum(abs(d) for d in drives) / settings.drive_speed + sum(abs(t) for t in turns) / settings.turn_speed
                + MOVE_OVERHEAD * (sum(abs(d) > SAME_POINT for d in drives) + sum(abs(t) > NO_TURN for t in turns)))

    raw = math.atan2(offset[1], offset[0])
    face = min((nearest_branch(raw, theta, math.pi) + k * math.pi for k in (-1, 0, 1)), key=lambda h: abs(h - theta))
    best = cost([math.hypot(*offset)], [face - theta, last - face])
    found = None
    for turn in SIDESTEP_TURNS:
        # Forwards turned towards the goal's side, or backwards turned away from it.
        for heading in (theta + math.copysign(float(turn), across), theta - math.copysign(float(turn), across)):
            slant = across / math.sin(heading - theta)
            first = along - slant * math.cos(heading - theta)
            here = cost([first, slant], [heading - theta, last - heading])
            if here >= best:
                continue
            corner = start + first * np.array([c, s])
            route = LineString([start, corner, goal])
            if blocked is not None and not blocked.is_empty and route.intersects(blocked):
                continue
            if not (pattern_clear(corner, theta, heading, settings, shade)
                    and pattern_clear(goal, heading, last, settings, shade)
                    and drive_clear(start, corner, theta, settings, shade)
                    and drive_clear(corner, goal, heading, settings, shade)):
                continue
            best, found = here, [(start, theta, first), (corner, heading, slant)]
    return found


def leg_heading(raw: float, theta: float, start: np.ndarray, end: np.ndarray, last: float | None,
                settings: PrintSettingsForMotion, shade=None) -> float:
    """The heading to drive a leg from ``start`` to ``end`` along, forwards or backwards: the least turn from
    ``theta`` whose pivot and drive keep the pattern in the image and off ``shade``, and (the last leg, ``last``
    given) the final pivot to ``last`` too."""
    near = nearest_branch(raw, theta, math.pi)
    options = sorted((near, near - math.pi, near + math.pi), key=lambda h: abs(h - theta))
    for heading in options:
        if (pattern_clear(start, theta, heading, settings, shade) and drive_clear(start, end, heading, settings, shade)
                and (last is None or pattern_clear(end, heading, last, settings, shade))):
            return heading
    return options[0]


def drive_clear(start: np.ndarray, end: np.ndarray, heading: float, settings: PrintSettingsForMotion,
                shade=None) -> bool:
    """Whether the pattern dots stay in the image, and off ``shade``, while the base drives from ``start`` to ``end``
    at ``heading``."""
    shaded = shade is not None and not shade.is_empty
    if not settings.pattern_dots or (settings.image is None and not shaded):
        return True
    count = max(2, int(math.ceil(float(np.linalg.norm(end - start)) / SHADE_STEP)) + 1)
    share = np.linspace(0.0, 1.0, count)[:, None]
    base = start[None, :] + share * (end - start)[None, :]
    dots = frame_to_floor(base[:, 0], base[:, 1], np.full(count, heading), settings.pattern_dots)
    x, y = dots[..., 0].ravel(), dots[..., 1].ravel()
    if settings.image is not None and not shapely.contains_xy(settings.image, x, y).all():
        return False
    return not shaded or not shapely.intersects_xy(shade, x, y).any()


def pattern_clear(base: np.ndarray, theta0: float, theta1: float, settings: PrintSettingsForMotion, shade=None) -> bool:
    """Whether the pattern dots stay in the image, and out of ``shade``, while the base at ``base`` turns from
    ``theta0`` to ``theta1``."""
    if not settings.pattern_dots or (settings.image is None and shade is None):
        return True
    theta = np.linspace(theta0, theta1, max(2, int(abs(theta1 - theta0) / TURN_CHECK_STEP) + 2))
    dots = frame_to_floor(np.full(len(theta), base[0]), np.full(len(theta), base[1]), theta, settings.pattern_dots)
    x, y = dots[..., 0].ravel(), dots[..., 1].ravel()
    if settings.image is not None and not shapely.contains_xy(settings.image, x, y).all():
        return False
    return shade is None or not shapely.intersects_xy(shade, x, y).any()


SHADE_STEP = 5.0
"""mm (or 5 mrad of turn per mm, for moves measured in radians). Spacing of the poses at which a move's pattern
dots are tested against the shade: under half a dot."""


def states_along(move: Move):
    """The move's states every SHADE_STEP along it (turns every SHADE_STEP / 1000 rad), both ends included: where
    its pattern dots are looked at."""
    step = SHADE_STEP / 1000.0 if move.unit == "rad" else SHADE_STEP
    return move.state(np.linspace(0.0, move.length, max(2, int(math.ceil(move.length / step)) + 1)))


def unseen(moves, kin: Kinematics, settings: PrintSettingsForMotion, shade) -> int:
    """How many of the pattern dots' positions, at poses every SHADE_STEP along ``moves``, the camera cannot see
    well: off the projected image, on ``shade``, or behind the arm (in plan view, conservatively: the arm's strip
    crosses the line from the camera to the dot)."""
    if not settings.pattern_dots or not moves:
        return 0
    dots = np.asarray(settings.pattern_dots, dtype=np.float64)
    shaded = shade is not None and not shade.is_empty
    states = [states_along(move) for move in moves]
    hits = 0
    if shaded or settings.image is not None:
        x, y, theta = (np.concatenate([getattr(state, name) for state in states]) for name in ("x", "y", "theta"))
        floor = frame_to_floor(x, y, theta, dots)
        x, y = floor[..., 0].ravel(), floor[..., 1].ravel()
        if shaded:
            hits += int(shapely.intersects_xy(shade, x, y).sum())
        if settings.image is not None:
            hits += int(len(x) - shapely.contains_xy(settings.image, x, y).sum())
    if settings.camera_at:
        hits += arm_in_sight(kin, np.concatenate([state.phi for state in states]), settings.camera_at, dots)
    return hits


def arm_in_sight(kin: Kinematics, phi: np.ndarray, camera_at, dots) -> int:
    """How many (arm angle, dot) pairs have the arm's strip across the line from the camera (``camera_at``, robot
    frame) to the dot, in plan view: conservatively, the arm hides the dot."""
    arcs = _hiding_arcs(tuple(map(float, kin.pivot)), float(kin.reach), float(kin.arm_width),
                        tuple(map(float, camera_at)), tuple(tuple(map(float, d)) for d in np.asarray(dots)))
    if len(arcs) == 0:
        return 0
    turn = np.mod(np.atleast_1d(np.asarray(phi, dtype=np.float64)), 2 * math.pi)[:, None]
    inside = ((turn >= arcs[:, 0]) & (turn < arcs[:, 1])) | ((turn + 2 * math.pi >= arcs[:, 0]) & (turn + 2 * math.pi < arcs[:, 1]))
    return int(inside.sum())


ARC_GRID = 1 << 14
"""Arm angles round the turn at which whether the arm hides each dot is first tested (then refined)."""


@functools.lru_cache(maxsize=32)
def _hiding_arcs(pivot: tuple, reach: float, width: float, camera_at: tuple, dots: tuple) -> np.ndarray:
    """The arm angles that hide each dot, as arcs (start in [0, 2 pi), end up to 4 pi), one row each: the strip
    from the joint hides a dot where it comes within half its width of the line from the camera to the dot.

    Tested round the turn on ARC_GRID angles, each change refined by bisection to 1e-12 rad: the arm and the line
    are fixed in the robot frame, so a planner asking about thousands of arm angles looks them up.
    """
    joint, camera = np.array(pivot), np.array(camera_at)

    def hides(angles: np.ndarray, dot: np.ndarray) -> np.ndarray:
        n = len(angles)
        tip = joint + reach * np.column_stack([np.cos(angles), np.sin(angles)])
        return segment_segment(np.tile(joint, (n, 1)), tip, np.tile(camera, (n, 1)), np.tile(dot, (n, 1))) < 0.5 * width

    grid = np.linspace(0.0, 2 * math.pi, ARC_GRID, endpoint=False)
    arcs = []
    for dot in np.array(dots, dtype=np.float64).reshape(-1, 2):
        hidden = hides(grid, dot)
        if hidden.all():
            arcs.append((0.0, 4 * math.pi))
            continue
        # Start at an angle that does not hide: every arc then begins and ends within one turn after it.
        first = int(np.argmin(hidden))
        order = np.roll(np.arange(ARC_GRID), -first)
        changes = np.flatnonzero(np.diff(hidden[np.append(order, first)].astype(np.int8)))
        edges = []
        for k in changes:
            lo = grid[order[k]] + (2 * math.pi if order[k] < first else 0.0)
            hi = lo + 2 * math.pi / ARC_GRID
            inside = bool(hidden[order[k]])
            while hi - lo > ANGLE_BISECTION:
                mid = 0.5 * (lo + hi)
                if bool(hides(np.array([mid]), dot)[0]) == inside:
                    lo = mid
                else:
                    hi = mid
            edges.append(hi)
        for start, end in zip(edges[0::2], edges[1::2]):
            offset = math.floor(start / (2 * math.pi)) * 2 * math.pi
            arcs.append((start - offset, end - offset))
    return np.array(arcs, dtype=np.float64).reshape(-1, 2)


def park_moves(layer: int, here: Pose, home: Pose, blocked, kin: Kinematics, settings: PrintSettingsForMotion,
               shade=None) -> list[Move]:
    """The trip home from ``here``, ending with the arm at its home angle (none if already there).

    Nothing follows the trip, so the arm may end on any branch of its home angle within its range and the base
    on either winding of its home heading: of the two nearest of each, the trip that keeps the most pattern dots
    in sight (off ``shade``, not behind the arm) and then turns the least is taken."""
    branches = sorted((home.phi + 2 * math.pi * k for k in range(-2, 3)
                       if kin.phi_min - NO_TURN <= home.phi + 2 * math.pi * k <= kin.phi_max + NO_TURN),
                      key=lambda b: abs(b - here.phi))[:2] or [here.phi]
    if (np.linalg.norm(here.base - home.base) < SHORTEST_PIECE and abs(wrap_angle(here.theta - home.theta)) < NO_TURN
            and abs(branches[0] - here.phi) < NO_TURN):
        return []
    near = nearest_branch(home.theta, here.theta, 2 * math.pi)
    best, found = None, []
    for phi in branches:
        for winding, theta in enumerate((near, near + 2 * math.pi if near < here.theta else near - 2 * math.pi)):
            trip = travel_moves(layer, here, Pose(home.x, home.y, theta, phi, here.z), blocked, kin, settings,
                                retract=True, shade=shade)
            score = (unseen(trip, kin, settings, shade), winding, abs(phi - here.phi))
            if best is None or score < best:
                best, found = score, trip
            if score[0] == 0:
                return found
    return found
