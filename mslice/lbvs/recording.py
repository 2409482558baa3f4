"""Calibration recordings: what the robot's camera tracked of the calibration dots, frame by frame, beside the
robot's own velocity log; made from the camera model (:func:`synthesize`) or by tracking a real video
(:mod:`mslice.lbvs.track`), and turned into optical-flow samples for training (:func:`flow_samples`).

docs/lbvs.md describes the file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constants import SAME_TIME
from ..camera.model import VIEW_REACH, Camera, footprint, visible_dots
from ..motion.timing import Trajectory
from .run import poses_at

EDGE_MARGIN = 3.0
"""px. How far inside the image's edge a dot must be for a tracker to follow it (a blob touching the edge is cut)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """A calibration recording.

    Per frame (``frames``,): ``t``, when the frame was stamped (s; a real
    logger stamps a frame when it arrives, a latency after its exposure),
    and ``v``, ``omega``, the robot's measured velocities at that stamp
    (mm/s, rad/s). Per observation (``m``,): the ``frame`` it belongs to,
    the ``dot`` id and its pixel ``u`` (m, 2). The robot's velocity log
    (``log_t``, ``log_v``, ``log_omega``) at its own rate, from which the
    training re-pairs frames and velocities once it has found the latency.
    ``truth``: the camera's profile section when the recording was made
    from the camera model (for checking what was learned), else empty.
    """

    t: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    frame: np.ndarray
    dot: np.ndarray
    u: np.ndarray
    log_t: np.ndarray
    log_v: np.ndarray
    log_omega: np.ndarray
    resolution: tuple[int, int]
    camera: str
    source: str
    truth: dict

    @property
    def frames(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class Imperfections:
    """What the camera and its tracker add to the truth (the profile's ``[camera]`` figures)."""

    frame_rate: float
    latency: float
    pixel_noise: float
    dropout: float


def synthesize(camera: Camera, run: Trajectory, dots: np.ndarray, *, imperfect: Imperfections, max_dots: int,
               seed: int, body: tuple[float, float], margin: float, name: str, truth: dict) -> Recording:
    """The recording the camera would make of floor ``dots`` (n, 2) while the robot drives ``run``.

    Frames are exposed at the frame rate from the run's start and stamped a
    latency later; the tracker follows up to ``max_dots`` dots, keeping those
    it already follows and taking up new ones (a seeded draw) as others leave
    the image (``margin`` px from its edge) or go behind the robot's ``body``
    (base radius, body height); in each frame it loses a ``dropout`` share
    of them for that frame, and each position has Gaussian ``pixel_noise``.
    """
    rng = np.random.default_rng(seed)
    exposed = np.arange(0.0, run.duration + SAME_TIME, 1.0 / imperfect.frame_rate)
    x, y, theta = poses_at(run, exposed).T
    view = footprint(camera, VIEW_REACH)
    tracked = np.zeros(0, dtype=np.int64)
    frames, ids, pixels = [], [], []
    for k in range(len(exposed)):
        visible, _, where = visible_dots(camera, (x[k], y[k], theta[k]), dots, body, margin, view)
        kept = tracked[np.isin(tracked, visible)]
        room = max_dots - len(kept)
        if room > 0:
            fresh = np.setdiff1d(visible, kept)
            kept = np.concatenate([kept, rng.permutation(fresh)[:room]])
        tracked = np.sort(kept)
        present = tracked[rng.random(len(tracked)) >= imperfect.dropout]
        if len(present):
            frames.append(np.full(len(present), k, dtype=np.int64))
            ids.append(present)
            pixels.append(where[np.searchsorted(visible, present)])
    u = np.vstack(pixels) if pixels else np.zeros((0, 2))
    u = u + rng.normal(0.0, imperfect.pixel_noise, u.shape)
    stamps = exposed + imperfect.latency
    return Recording(
        t=stamps, v=np.interp(stamps, run.t, run.v), omega=np.interp(stamps, run.t, run.omega),
        frame=np.concatenate(frames) if frames else np.zeros(0, dtype=np.int64),
        dot=np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64), u=u,
        log_t=run.t.copy(), log_v=run.v.copy(), log_omega=run.omega.copy(), resolution=tuple(camera.resolution),
        camera=name, source="synth", truth=dict(truth))


def tracked(frame: np.ndarray, dot: np.ndarray, u: np.ndarray, stamps: np.ndarray,
            log: tuple[np.ndarray, np.ndarray, np.ndarray], resolution: tuple[int, int], name: str) -> Recording:
    """The recording of dots tracked in a real camera's frames (stamped ``stamps``) beside the robot's velocity
    ``log`` (t, v, omega)."""
    log_t, log_v, log_omega = log
    return Recording(t=stamps, v=np.interp(stamps, log_t, log_v), omega=np.interp(stamps, log_t, log_omega),
                     frame=frame, dot=dot, u=u, log_t=log_t, log_v=log_v, log_omega=log_omega,
                     resolution=tuple(resolution), camera=name, source="track", truth={})


@dataclass(frozen=True, eq=False)
class FlowSamples:
    """Optical-flow samples: for each dot seen in two consecutive frames, its pixel halfway ``u`` (n, 2), its
    flow ``f`` (n, 2) px, the robot's motion meanwhile ``w`` (n, 2): distance (mm) and turn (rad), and the
    ``frame`` the pair starts at."""

    u: np.ndarray
    f: np.ndarray
    w: np.ndarray
    frame: np.ndarray

    def __len__(self) -> int:
        return len(self.f)

    def take(self, rows) -> "FlowSamples":
        return FlowSamples(self.u[rows], self.f[rows], self.w[rows], self.frame[rows])


def flow_samples(rec: Recording, delay: float) -> FlowSamples:
    """The recording's flow samples, frames taken as exposed ``delay`` s before their stamps: the robot's motion
    between two exposures is the integral of its velocity log between them."""
    order = np.lexsort((rec.frame, rec.dot))
    dot, frame, u = rec.dot[order], rec.frame[order], rec.u[order]
    pair = np.flatnonzero((dot[1:] == dot[:-1]) & (frame[1:] == frame[:-1] + 1))
    first, second = pair, pair + 1
    return FlowSamples(0.5 * (u[first] + u[second]), u[second] - u[first], motion(rec, frame[first], delay),
                       frame[first])


def motion(rec: Recording, frame: np.ndarray, delay: float) -> np.ndarray:
    """The robot's motion (n, 2): distance (mm) and turn (rad) between the exposures of frames ``frame`` and
    ``frame + 1``, taken ``delay`` s before their stamps."""
    exposed = rec.t - delay
    a, b = exposed[frame], exposed[frame + 1]
    columns = []
    for values in (rec.log_v, rec.log_omega):
        running = _integral(rec.log_t, values)
        columns.append(np.interp(b, rec.log_t, running) - np.interp(a, rec.log_t, running))
    return np.column_stack(columns)


def _integral(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The running integral of ``values`` over ``t`` (trapezoids), zero at the first sample."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(t))])
