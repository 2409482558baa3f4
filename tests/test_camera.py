"""The camera model: lenses, where it sees the floor, the true interaction matrix, its body, rendered frames."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mslice.camera import behind_body, camera_for, dots_in_view, render_frame, sees
from mslice.errors import MsliceError
from mslice.geometry import floor_to_frame
from mslice.profile import load_profile
from mslice.projector.pattern import dot_layout

FISHEYE = {"camera.model": "fisheye", "camera.fov": [math.radians(160), math.radians(120)]}
RADTAN = {"camera.model": "radtan", "camera.distortion": [-0.2, 0.05, 0.001, -0.002]}


def camera(overrides=None):
    return camera_for(load_profile("prototype", overrides or {}).camera)


@pytest.mark.parametrize("lens", [None, RADTAN, FISHEYE], ids=["pinhole", "radtan", "fisheye"])
@settings(max_examples=40, deadline=None)
@given(st.floats(20, 620), st.floats(20, 460))
def test_a_pixel_sees_the_floor_point_that_projects_back_onto_it(lens, u, v):
    cam = camera(lens)
    floor = cam.floor_points(np.array([[u, v]]))
    if not np.isfinite(floor).all():
        # Only the fisheye looks above the horizon, or past its 160 degrees (the image's corners).
        ray = cam.rays(np.array([[u, v]]))[0]
        assert lens is FISHEYE and (ray[2] >= 0 or ray @ cam.rotation[:, 2] <= math.cos(math.radians(80)))
        return
    pixel, ahead = cam.project(np.column_stack([floor, [0.0]]))
    assert ahead[0]
    assert np.allclose(pixel[0], [u, v], atol=1e-6)


def test_the_default_camera_is_a_pi_camera_v2_looking_right_at_the_pattern():
    cam = camera()
    assert cam.resolution == (640, 480)
    assert cam.focal[0] == pytest.approx(320 / math.tan(math.radians(31.1)), rel=1e-4)
    profile = load_profile("prototype")
    dots = dot_layout(profile.projector.pattern_dots, profile.projector.pattern_spacing) + profile.projector.pattern_offset
    pixels = dots_in_view(cam, dots)
    # The pattern sits in the middle of the image: every dot well inside it.
    assert (cam.in_image(pixels, 0.0) > 100).all()
    # The dot straight to the right of the camera, on its axis, is at the image's centre column.
    centre = dots_in_view(cam, np.array([[0.0, -310.0]]))[0]
    assert centre[0] == pytest.approx(320.0, abs=1e-3)


@pytest.mark.parametrize("lens", [None, RADTAN, FISHEYE], ids=["pinhole", "radtan", "fisheye"])
def test_the_interaction_matrix_predicts_the_flow_of_a_small_motion(lens):
    """Drive a little (v dt, omega dt) and compare each floor point's pixel shift with L_e w."""
    cam = camera(lens)
    pixels = np.array([[320.0, 300.0], [150.0, 400.0], [500.0, 350.0], [400.0, 250.0]])
    floor = cam.floor_points(pixels)
    matrices = cam.interaction(pixels)
    v, omega, dt = 20.0, 0.04, 1e-3
    # The base after dt: a point fixed on the floor moves the other way in the robot frame.
    x, y, theta = v * dt * math.cos(0.5 * omega * dt), v * dt * math.sin(0.5 * omega * dt), omega * dt
    moved = floor_to_frame(x, y, theta, floor)[0]
    after = cam.project(np.column_stack([moved, np.zeros(len(moved))]))[0]
    predicted = pixels + np.einsum("nij,j->ni", matrices, [v * dt, omega * dt])
    assert np.allclose(after, predicted, atol=2e-4)
    assert (np.abs(after - pixels) > 0.01).any()


def test_the_body_hides_the_floor_close_beside_it():
    cam = camera()
    points = np.array([[0.0, -100.0], [0.0, -170.0], [0.0, -190.0], [0.0, 0.0]])
    hidden = behind_body(cam, points, 105.0, 192.0)
    # Under the camera and under the base: hidden. The line from the camera 205 mm up, 5 mm inside the body's edge,
    # to a point 70 mm beyond it crosses the edge at 190.4 mm, under the body's top; to a point 90 mm beyond it, at
    # 193.6 mm: seen.
    assert hidden.tolist() == [True, True, False, True]
    assert behind_body(cam, points[2:3], 105.0, 194.0).tolist() == [True]
    _, seen = sees(cam, points, 105.0, 192.0)
    assert seen.tolist() == [False, False, True, False]


def test_a_fisheye_wider_than_a_full_turn_is_refused():
    settings = dataclasses.replace(load_profile("prototype").camera, model="fisheye", fov=(7.0, 5.0))
    with pytest.raises(MsliceError, match="fisheye"):
        camera_for(settings)


def test_rendered_dots_are_centred_where_the_model_projects_them():
    cam = camera()
    rng = np.random.default_rng(1)
    local = np.column_stack([rng.uniform(-150, 150, 80), rng.uniform(-500, -200, 80)])
    # Keep dots apart, so that their blobs do not overlap.
    keep = [0]
    for k in range(1, len(local)):
        if np.min(np.linalg.norm(local[keep] - local[k], axis=1)) > 60:
            keep.append(k)
    local = local[keep]
    image = render_frame(cam, (0.0, 0.0, 0.0), local, 3.0, (105.0, 192.0))
    pixels, seen = sees(cam, local, 105.0, 192.0, margin=10.0)
    assert seen.sum() >= 10
    rows, cols = np.indices(image.shape)
    for u, v in pixels[seen]:
        window = (np.abs(cols + 0.5 - u) < 14) & (np.abs(rows + 0.5 - v) < 14)
        weight = image * window
        centre = ((cols + 0.5) * weight).sum() / weight.sum(), ((rows + 0.5) * weight).sum() / weight.sum()
        assert centre == pytest.approx((u, v), abs=0.03)
