"""The sections of a profile and their keys: each key's default (the reference prototype's value), unit, range and
meaning, declared once; :mod:`mslice.profile` loads, validates and lists them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

SEAM_MODES = ("aligned", "nearest", "rear", "random")
CORNER_MODES = ("compensate", "fixed-arm")
LENS_MODELS = ("pinhole", "radtan", "fisheye")
DOT_RENDERINGS = ("anti-aliased", "whole-pixel")
CONTROL_MODES = ("feedforward", "paper")
PAPER_ERRORS = ("flow", "offset")


def _key(default, unit: str, doc: str, *, min=None, max=None, above=None, choices=None):
    """Declare one profile key: default, unit, inclusive ``min``/``max`` or exclusive ``above``."""
    return field(
        default=default,
        metadata={"unit": unit, "doc": doc, "min": min, "max": max, "above": above, "choices": choices},
    )


@dataclass(frozen=True)
class PrintSettings:
    """How the walls are laid down: beads, layers, speeds, temperatures."""

    nozzle_diameter: float = _key(0.8, "mm", "Nozzle bore.", above=0.0, max=10.0)
    bead_width: float = _key(1.0, "mm", "Width of one bead; walls are spaced by it.", above=0.0, max=20.0)
    layer_height: float = _key(0.4, "mm", "Height of every layer above the first.", above=0.0, max=10.0)
    first_layer_height: float = _key(0.4, "mm", "Height of the first layer.", above=0.0, max=10.0)
    walls: int = _key(2, "", "Wall loops per island; wall 0 is the outermost.", min=1, max=100)
    seam: str = _key("aligned", "", "Where each loop starts and ends.", choices=SEAM_MODES)
    seam_seed: int = _key(0, "", "Seed of the `random` seam mode.", min=0)
    seam_stagger: float = _key(3.0, "mm", "Distance along the loop between the seams of successive walls.", min=0.0)
    path_tolerance: float = _key(0.05, "mm", "How far the nozzle may be from the designed wall path while extruding.", above=0.0, max=5.0)
    z_hop: float = _key(1.0, "mm", "Nozzle lift above everything printed, for travel.", min=0.0, max=100.0)
    overprint_length: float = _key(0.0, "mm", "Wall retraced at each sharp corner with extra material; 0 for none.", min=0.0, max=1000.0)
    overprint_angle: float = _key(0.785398, "rad", "Corners turning more than this get an overprint pass.", min=0.0, max=3.15)
    overprint_flow: float = _key(0.5, "fraction", "Material of an overprint pass, as a share of a full bead.", above=0.0, max=2.0)
    overprint_passes: int = _key(1, "", "Back-and-forth overprint passes at each corner.", min=1, max=20)
    overprint_skip: tuple[tuple[float, float], ...] = _key(
        (), "mm", "Corners [x, y] on the floor that get no overprint (points such as a sword's tip), within 5 mm."
    )
    edge_passes: int = _key(
        1, "", "Layers each edge is printed on, back and forth, before the base turns to the next edge; odd, 1 for "
        "layer by layer (one robot only).", min=1, max=15
    )
    simplify_tolerance: float = _key(
        0.01, "mm", "Largest distance a simplified outline may move from the sliced one.", min=0.0, max=1.0
    )
    gap_closing: float = _key(
        2.0, "mm", "Largest gap in a layer's section that is closed by a straight piece of outline, for a mesh that is "
        "not a closed solid (a hole, a seam of triangles that do not meet); PrusaSlicer closes up to 2 mm.", min=0.0,
        max=10.0
    )
    print_speed: float = _key(20.0, "mm/s", "Nozzle speed along the walls.", above=0.0, max=1000.0)
    first_layer_speed: float = _key(10.0, "mm/s", "Nozzle speed along the walls of the first layer.", above=0.0, max=1000.0)
    travel_speed: float = _key(25.0, "mm/s", "Nozzle speed between walls, not extruding.", above=0.0, max=1000.0)
    filament_diameter: float = _key(1.75, "mm", "Diameter of the filament fed to the hotend.", above=0.0, max=10.0)
    filament_density: float = _key(1.24, "g/cm^3", "Density of the material, for the mass estimate.", above=0.0, max=25.0)
    pressure_advance: float = _key(0.0, "s", "Feed leads nozzle speed by this times its acceleration; 0 for none.", min=0.0, max=2.0)
    retract_length: float = _key(1.0, "mm", "Filament pulled back before a travel.", min=0.0, max=50.0)
    retract_speed: float = _key(30.0, "mm/s", "Filament speed while retracting and priming.", above=0.0, max=500.0)
    nozzle_temperature: float = _key(210.0, "degC", "Hotend temperature.", min=0.0, max=500.0)
    first_layer_nozzle_temperature: float = _key(215.0, "degC", "Hotend temperature for the first layer.", min=0.0, max=500.0)
    fan_speed: float = _key(1.0, "fraction", "Part cooling fan from the second layer on, 0 to 1.", min=0.0, max=1.0)


@dataclass(frozen=True)
class RobotSettings:
    """The printing robot: a base (differential drive or mecanum), revolute arm, lead-screw z axis."""

    kind: str = _key("diff-drive-arm", "", (
        "Kinematics of the robot: diff-drive-arm (two wheels: drives along its heading, turns in place) or omni "
        "(four mecanum wheels: moves in any direction whatever its heading)."
    ), choices=("diff-drive-arm", "omni"))
    base_radius: float = _key(105.0, "mm", "Radius of the base's disc footprint.", above=0.0, max=5000.0)
    clearance: float = _key(15.0, "mm", "Gap the base keeps from printed material.", min=0.0, max=1000.0)
    wheel_separation: float = _key(160.0, "mm", "Distance between the left and right drive wheels.", above=0.0, max=5000.0)
    wheel_base: float = _key(160.0, "mm", "Distance between the front and rear axles of an omni base's four wheels "
                             "(unused by diff-drive-arm).", above=0.0, max=5000.0)
    arm_pivot: tuple[float, float] = _key((0.0, 0.0), "mm", "Arm joint position [x, y] in the robot frame (x forward).")
    arm_reach: float = _key(200.0, "mm", "Horizontal distance from the arm joint to the nozzle.", above=0.0, max=10000.0)
    arm_width: float = _key(40.0, "mm", "Width of the arm from joint to nozzle, for checks between robots.", min=0.0, max=1000.0)
    phi_min: float = _key(-2 * math.pi, "rad", "Lowest arm joint angle, relative to the heading.", min=-20.0, max=20.0)
    phi_max: float = _key(2 * math.pi, "rad", "Highest arm joint angle, relative to the heading.", min=-20.0, max=20.0)
    max_arm_rate: float = _key(0.5, "rad/s", "Fastest arm joint rotation.", above=0.0, max=100.0)
    max_arm_accel: float = _key(1.0, "rad/s^2", "Largest arm joint acceleration.", above=0.0, max=1000.0)
    z_travel: float = _key(150.0, "mm", "Nozzle height range of the lead screw, from the floor up.", above=0.0, max=10000.0)
    max_z_speed: float = _key(5.0, "mm/s", "Fastest lead-screw motion.", above=0.0, max=1000.0)
    max_z_accel: float = _key(20.0, "mm/s^2", "Largest lead-screw acceleration.", above=0.0, max=10000.0)
    max_speed: float = _key(25.0, "mm/s", "Fastest linear speed of the base.", above=0.0, max=10000.0)
    max_angular_speed: float = _key(0.05, "rad/s", "Fastest turning rate of the base.", above=0.0, max=100.0)
    max_accel: float = _key(50.0, "mm/s^2", "Largest linear acceleration of the base.", above=0.0, max=100000.0)
    max_angular_accel: float = _key(0.1, "rad/s^2", "Largest angular acceleration of the base.", above=0.0, max=1000.0)
    max_jerk: float = _key(200.0, "mm/s^3", "Largest linear jerk of the base.", above=0.0, max=1e7)
    max_angular_jerk: float = _key(0.5, "rad/s^3", "Largest angular jerk of the base.", above=0.0, max=1e5)
    max_wheel_speed: float = _key(30.0, "mm/s", "Fastest speed of either wheel over the floor.", above=0.0, max=10000.0)
    body_height: float = _key(192.0, "mm", "Height of the base's body above the floor (a TurtleBot3 Burger's), for lines of "
                              "sight.", min=0.0, max=5000.0)
    arm_height: float = _key(60.0, "mm", "Height of the arm's top above the nozzle tip, for lines of sight.", min=0.0,
                             max=5000.0)
    sample_rate: float = _key(50.0, "Hz", "Rows per second of the schedule: the shared clock's tick.", above=0.0, max=1000.0)
    corner_mode: str = _key("compensate", "", (
        "How the base turns at a corner bulging away from it: compensate (the arm turns back, the nozzle stays on the "
        "vertex) or fixed-arm (the prototype's: the arm held, the nozzle sweeps the corner round)."
    ), choices=CORNER_MODES)


@dataclass(frozen=True)
class ProjectorSettings:
    """The ceiling projector whose image on the floor guides the robots."""

    resolution: tuple[int, int] = _key((800, 600), "px", "Image size [width, height].")
    frame_rate: float = _key(30.0, "Hz", "Frames per second the projector plays.", above=0.0, max=1000.0)
    homography: tuple[tuple[float, float, float], ...] = _key(
        (), "", "Floor (mm) to pixel matrix, 3 rows of 3; empty: fitted to floor_corners."
    )
    pattern_dots: int = _key(5, "", "Dots in each robot's servo pattern.", min=2, max=50)
    pattern_spacing: float = _key(40.0, "mm", "Distance between neighbouring dots of a servo pattern.", above=0.0, max=1000.0)
    pattern_dot_size: float = _key(12.0, "mm", "Diameter of one pattern dot on the floor.", above=0.0, max=200.0)
    pattern_offset: tuple[float, float] = _key(
        (0.0, -310.0), "mm", "Centre [x, y] of the servo pattern in the robot frame (x forward), in the camera's view, beyond the arm's reach: by default to the base's right, away from the wall its arm reaches to on its left."
    )
    pattern_search: float = _key(60.0, "mm", "Farthest from pattern_offset, in x and in y, that mslice split may draw the "
                                 "pattern where the plan fails only for where the pattern is (30 mm steps); 0: always "
                                 "at pattern_offset.", min=0.0, max=300.0)
    floor_corners: tuple[tuple[float, float], ...] = _key(
        ((-1220.0, 910.0), (1220.0, 910.0), (1220.0, -910.0), (-1220.0, -910.0)),
        "mm",
        "Floor positions [x, y] of the image corners: top-left, top-right, bottom-right, bottom-left.",
    )
    tiles: tuple[tuple[tuple[float, float], ...], ...] = _key(
        (), "mm", "Several projectors tiling the floor: the floor positions [x, y] of each one's image corners (top-left, "
        "top-right, bottom-right, bottom-left), four per projector, each of this resolution and frame rate; the floor "
        "is their union. Empty: one projector, homography or floor_corners.")
    tile_homographies: tuple[tuple[tuple[float, float, float], ...], ...] = _key(
        (), "", "Floor (mm) to pixel matrix of each tile, 3 rows of 3, as `mslice projector fit` prints them; empty: "
        "each fitted to its tile's corners.")
    blend_time: float = _key(1.0, "s", "How long two projectors cross-fade a robot's pattern handed from one to the "
                             "other while the robot extrudes, so that it moves by their misregistration smoothly; 0: "
                             "at once.", min=0.0, max=60.0)
    tile_margin: float = _key(10.0, "px", "Least distance inside a tile's edge at which a pattern is handed over to "
                              "the next tile, on top of the dots' own radius.", min=0.0, max=1000.0)
    dot_rendering: str = _key("anti-aliased", "", "How the video draws a dot: anti-aliased at its sub-pixel centre, or "
                              "whole-pixel (centred on the pixel its centre falls in: the pattern moves in steps of one "
                              "projector pixel).", choices=DOT_RENDERINGS)
    pattern_colours: tuple[tuple[int, int, int], ...] = _key(
        (), "", "Colour [r, g, b] (0-255) of each robot's pattern, in robot order; empty: hues spread evenly round the "
        "colour wheel.")


@dataclass(frozen=True)
class CameraSettings:
    """Each robot's camera, which watches the robot's own pattern on the floor (docs/camera.md gives the sources)."""

    model: str = _key("pinhole", "", "Lens model: pinhole, radtan (radial-tangential distortion) or fisheye "
                      "(equidistant).", choices=LENS_MODELS)
    resolution: tuple[int, int] = _key((640, 480), "px", "Image size [width, height].")
    fov: tuple[float, float] = _key((1.085595, 0.851721), "rad", "Field of view [horizontal, vertical] the intrinsics "
                                    "follow from where none are given (a Raspberry Pi Camera v2: 62.2 x 48.8 deg).")
    intrinsics: tuple[float, ...] = _key((), "px", "Focal lengths and principal point [fx, fy, cx, cy]; empty: from fov, "
                                         "centred.")
    distortion: tuple[float, ...] = _key((), "", "Lens distortion: [k1, k2, p1, p2] for radtan, [k1, k2, k3, k4] for "
                                         "fisheye; empty: none.")
    mount: tuple[float, float, float] = _key((0.0, -100.0, 205.0), "mm", "Camera position [x, y, height] in the robot "
                                             "frame (x forward), on the right of the body, above it.")
    mount_angles: tuple[float, float, float] = _key((-math.pi / 2, 0.82, 0.0), "rad", "Camera [yaw, pitch down, roll] in "
                                                    "the robot frame: by default facing right, 47 deg down, at the "
                                                    "pattern.")
    frame_rate: float = _key(30.0, "Hz", "Frames per second the camera delivers.", above=0.0, max=1000.0)
    latency: float = _key(0.1, "s", "Time from a frame's exposure to its use by the controller.", min=0.0, max=10.0)
    pixel_noise: float = _key(0.25, "px", "Standard deviation of a tracked dot's position in the image.", min=0.0,
                              max=100.0)
    dropout: float = _key(0.02, "fraction", "Share of the dots in view the tracker loses in any one frame.", min=0.0,
                          max=0.9)


@dataclass(frozen=True)
class SimSettings:
    """The world ``mslice simulate`` runs a plan in, and the controller the robot runs (docs/simulate.md gives the
    sources of the figures)."""

    control_mode: str = _key("feedforward", "", "Controller: feedforward (the schedule's speeds fed forward, the "
                             "pattern's error fed back) or paper (the paper's law, feedback alone).",
                             choices=CONTROL_MODES)
    paper_error: str = _key("flow", "", "The paper mode's error e: flow (the dots' optical flow from the previous "
                            "frame to the current one, the paper's law for a moving pattern) or offset (the dots' "
                            "offset from where they should be seen).", choices=PAPER_ERRORS)
    gain: float = _key(2.0, "1/s", "Feedback gain on the pose error the pattern shows (feedforward mode).",
                       above=0.0, max=100.0)
    gain_far: float = _key(5.9, "1/s", "The paper mode's gain lambda far from the pattern, and without its "
                           "constraints: pi / (4 tau), 45 deg of phase margin for the loop's delay tau = 0.133 s "
                           "(camera latency, half a camera frame, half a motor period).", above=0.0, max=100.0)
    gain_near: float = _key(2.76, "1/s", "The paper mode's gain lambda near the pattern (its split lambda): "
                            "1 / (e tau), the fastest that does not overshoot for that delay.", above=0.0, max=100.0)
    near_error: float = _key(20.0, "px", "RMS dot error below which the paper mode uses gain_near.", min=0.0,
                             max=10000.0)
    speed_cap: float = _key(25.0, "mm/s", "The paper mode's cap on the base's speed (the paper's constraint: "
                            "0.025 m/s).", above=0.0, max=10000.0)
    turn_cap: float = _key(0.05, "rad/s", "The paper mode's cap on the base's turning rate (the paper's "
                           "constraint).", above=0.0, max=100.0)
    constraints: int = _key(1, "", "1: the paper's control constraints (split lambda, the speed caps speed_cap and "
                            "turn_cap, the rotation mode that steers on any three dots); 0: none of them.", min=0, max=1)
    error_filter: float = _key(0.1, "s", "Time constant of the low-pass filter on the pose error the pattern shows "
                               "(feedforward mode), against pixel noise; 0 for none.", min=0.0, max=10.0)
    min_dots: int = _key(3, "", "Fewest tracked dots the controller steers on; with fewer it has lost the pattern.",
                         min=1, max=50)
    motor_rate: float = _key(30.0, "Hz", "Rate the wheel speed commands are updated at (a TurtleBot3's motor loop).",
                             above=0.0, max=10000.0)
    wheel_radius: float = _key(33.0, "mm", "Wheel radius the robot believes (a TurtleBot3 Burger's).", above=0.0,
                               max=1000.0)
    speed_step: float = _key(0.229, "rpm", "Wheel speed quantum of the servos (a Dynamixel XL430's velocity unit).",
                             min=0.0, max=100.0)
    top_wheel_speed: float = _key(220.0, "mm/s", "Fastest a wheel turns whatever it is told (a TurtleBot3 Burger's "
                                  "top speed).", above=0.0, max=10000.0)
    wheel_accel: float = _key(1000.0, "mm/s^2", "Fastest change of a wheel's speed (assumed: the firmware sets no "
                              "profile acceleration and the servo's torque allows about this).", above=0.0, max=1e6)
    wheel_radius_error: float = _key(0.0, "fraction", "True wheel radius over the believed one, less 1 (both "
                                     "wheels).", min=-0.5, max=0.5)
    track_error: float = _key(0.0, "fraction", "True wheel separation over robot.wheel_separation, less 1.",
                              min=-0.5, max=0.5)
    slip: float = _key(0.0, "fraction", "Share of each wheel's speed lost to slip, steadily.", min=0.0, max=0.5)
    slip_noise: float = _key(0.005, "fraction", "Standard deviation of each wheel's slip, drawn afresh every motor "
                             "update (assumed for rubber tyres on paper; not measured).", min=0.0, max=0.5)
    tile_offset: float = _key(0.45, "mm", "With several projectors: how far each one truly draws the floor from where "
                              "its fitted homography says, in a direction drawn from the seed (with `tile_rotation`, "
                              "0.9 mm at most anywhere in a 2.44 m x 1.82 m image: 0.3 px, the seam tolerance "
                              "`mslice projector fit` holds two projectors to); one projector's moves the whole print "
                              "with it and is not drawn.", min=0.0, max=100.0)
    tile_rotation: float = _key(0.0003, "rad", "With several projectors: how far each one is truly turned about its "
                                "image's centre, either way as the seed draws (0.46 mm at the corner of a 2.44 m x "
                                "1.82 m image).", min=0.0, max=0.1)
    hue_window: float = _key(0.04, "fraction", "Hue either side of a robot's own pattern colour its colour filter "
                             "passes, as a share of the colour wheel (about 15 deg).", min=0.0, max=0.5)
    give_up: float = _key(100.0, "mm", "How far a base may stray from where its plan puts it before the print counts as "
                          "failed there and the robot is stopped (as its operator would).", above=0.0, max=100000.0)
    track_gate: float = _key(15.0, "px", "Farthest a tracked dot may be from where the tracker looks for it.",
                             above=0.0, max=10000.0)


@dataclass(frozen=True)
class FleetSettings:
    """Several robots on one floor."""

    safety_distance: float = _key(50.0, "mm", "Least gap between the shapes of any two robots.", min=0.0, max=10000.0)
    homes: tuple[tuple[float, float, float], ...] = _key(
        ((-700.0, -450.0, math.pi), (700.0, 450.0, 0.0), (1000.0, -700.0, -0.5 * math.pi),
         (-1000.0, 700.0, 0.5 * math.pi)),
        "mm, mm, rad",
        "Start and park poses [x, y, theta] of the robots, in order.",
    )
    junction_overlap: float = _key(2.0, "bead widths", "Wall printed by both robots at each junction between their arcs, so that the joint bonds.",
                                   min=0.0, max=20.0)
    junction_stagger: float = _key(10.0, "mm", "Distance along the wall that junctions move from one layer to the next, against a weak vertical seam.",
                                   min=0.0, max=1000.0)
    junction_corner_distance: float = _key(20.0, "mm", "Least distance along the wall from a junction to a corner: junctions sit on straight stretches.",
                                           min=0.0, max=1000.0)
    lag_margin: float = _key(2.0, "s", "How late behind its schedule any robot may run, which the plan keeps safe: "
                             "robots keep the safety distance between any two poses this close in time, and a bead "
                             "laid on another robot's waits this long after it (docs/plan-format.md gives the "
                             "source).", min=0.0, max=30.0)
