"""Learning the interaction matrix ``L_e(u)`` from a recording's optical flow (the paper's LBVS).

``L_e(u)`` (2 x 2) maps the robot's motion ``w = [distance, turn]`` between
two frames to the flow ``f`` of a floor point seen at pixel ``u``; as a
matrix of velocities it is the same: pixel velocity per ``[v, omega]``.
Two fits, each minimising the paper's loss ``mean ||L_e(u) w - f||^2``:

- ``mlp``: the paper's ReLU MLP 2-64-64-64-4 of the normalised pixel,
  trained with a hand-written backward pass and Adam on shuffled
  mini-batches, the best epoch on held-out frames kept (early stopping);
- ``planar``: what the paper states as prior knowledge made exact. A
  homography maps the floor to the image, and the floor moves rigidly in
  the robot frame, so each column of ``L_e`` is the flow of a plane under a
  rigid motion: the 8-parameter quadratic field
  ``(a1 + a2 x + a3 y + a7 x^2 + a8 x y, a4 + a5 x + a6 y + a7 x y + a8 y^2)``;
  16 parameters in all, linear in the loss: one least-squares solve. Exact
  for a pinhole lens, approximate where the lens distorts.

- ``camera``: the lens fit (:mod:`mslice.lbvs.lens`): the lens family the
  robot's profile names, its intrinsics, distortion and mount found by
  nonlinear least squares; exact for every lens family mslice models.

All are fitted on the same frames and judged on the same held-out frames;
the best is the model's default. Before fitting, the latency between
exposure and stamp is found as the shift of the velocity log that explains
the flow best (a cubic field fitted by least squares at each shift).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import MsliceError
from ..profile import CameraSettings
from .lens import LensFit, fit_lens, profile_figures
from .recording import FlowSamples, Recording, flow_samples, motion

FITS = ("mlp", "planar", "camera")
"""The fits, by name."""

HIDDEN = (64, 64, 64)
"""The MLP's hidden layers (the paper's)."""

BLOCK_FRAMES = 30
"""Frames per block of the held-out split: neighbouring frames share their motion, so whole blocks are held out."""

DELAY_RANGE = (-1.0, 1.0)
"""s. Shifts of the velocity log against the frame stamps searched for the latency."""

DELAY_SAMPLES = 60_000
"""Flow samples the latency search fits at each shift (spread over the recording)."""

MIN_SAMPLES = 1000
"""Fewest flow samples a recording must give to be trained on."""

PREFERENCE = ("camera", "planar", "mlp")
"""The fits from the most structured to the least: which the default is where they explain the flow alike."""

SIGNIFICANCE = 2.0
"""Standard errors by which a fit must explain the held-out flow worse than the best to lose a tie."""

COVERAGE_CELLS = (32, 24)
"""Cells across and down the image of the model's coverage map (training samples per cell)."""

ADAM_EPSILON = 1e-8
"""Adam's guard against dividing by a vanishing second moment (Kingma and Ba's value, with their 0.9 and 0.999)."""


@dataclass(frozen=True)
class TrainSettings:
    """How to train: seed, most epochs, mini-batch, Adam's step size, epochs without improvement before stopping,
    share of frames held out, and the latency (None: found from the recording)."""

    seed: int = 0
    epochs: int = 10
    batch: int = 4096
    learning_rate: float = 3e-3
    patience: int = 5
    held_out: float = 0.15
    delay: float | None = None


@dataclass(frozen=True, eq=False)
class Scales:
    """Input and output normalisation: pixel centre and scale, the motion's and the flow's typical size."""

    centre: np.ndarray
    scale: float
    w_scale: np.ndarray
    f_scale: float

    def pixels(self, u: np.ndarray) -> np.ndarray:
        return (np.asarray(u, dtype=np.float64) - self.centre) / self.scale


@dataclass(frozen=True, eq=False)
class Mlp:
    """The trained MLP: weights and biases of each layer (float64), with its scales."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    scales: Scales

    def matrices(self, u: np.ndarray) -> np.ndarray:
        """``L_e`` (n, 2, 2) at pixels ``u`` (n, 2): px per mm and px per rad."""
        out = _forward(self.weights, self.biases, self.scales.pixels(u))[-1]
        return out.reshape(-1, 2, 2) * self.scales.f_scale / self.scales.w_scale[None, None, :]


@dataclass(frozen=True, eq=False)
class Planar:
    """The structured fit: the 8 coefficients of each column's quadratic field (2, 8), with its scales."""

    coefficients: np.ndarray
    scales: Scales

    def matrices(self, u: np.ndarray) -> np.ndarray:
        basis = _planar_basis(self.scales.pixels(u))
        columns = np.einsum("nrk,ck->nrc", basis, self.coefficients)
        return columns * self.scales.f_scale / self.scales.w_scale[None, None, :]


@dataclass(frozen=True, eq=False)
class InteractionModel:
    """A learned interaction matrix: both fits, which is the default, and what training measured."""

    mlp: Mlp
    planar: Planar
    default: str
    resolution: tuple[int, int]
    camera: str
    metrics: dict
    coverage: np.ndarray
    """Training samples per cell of the image (COVERAGE_CELLS, rows down): where the model has seen the floor."""
    lens: LensFit
    truth: dict = field(default_factory=dict)
    """The camera's profile section where the recording came from the camera model; empty otherwise."""

    def matrices(self, u: np.ndarray, fit: str | None = None) -> np.ndarray:
        """``L_e`` (n, 2, 2) at pixels ``u`` (n, 2) by ``fit`` (the default if None); the camera fit's is NaN where
        a pixel sees no floor."""
        return {"mlp": self.mlp, "planar": self.planar, "camera": self.lens}[fit or self.default].matrices(u)


def train(rec: Recording, settings: TrainSettings, nominal: CameraSettings, report=None) -> InteractionModel:
    """Every fit on ``rec`` (see the module), the lens fit from the profile's camera ``nominal``; ``report(what,
    done, total)`` hears of the epochs. Runs on one BLAS thread: the MLP's small matrices run faster so than on
    two, and the result is the same on any machine size."""
    with threadpool_limits(1):
        return _train(rec, settings, nominal, report)


def _train(rec: Recording, settings: TrainSettings, nominal: CameraSettings, report) -> InteractionModel:
    delay = settings.delay if settings.delay is not None else estimate_delay(rec)
    samples = flow_samples(rec, delay)
    if len(samples) < MIN_SAMPLES:
        raise MsliceError(f"the recording gives {len(samples)} flow samples (a dot seen in two frames running); "
                          f"training needs at least {MIN_SAMPLES}")
    fit, held = _split(samples, rec.frames, settings)
    scales = _scales(fit, rec.resolution)
    planar = fit_planar(fit, scales)
    if report is not None:
        report("fitting the lens", 0, 1)
    lens = fit_lens(fit, nominal, tuple(rec.resolution))
    mlp, history = fit_mlp(fit, held, scales, settings, report)
    metrics = {"delay": delay, "samples": len(fit), "held_out_samples": len(held),
               "frames": rec.frames, "epochs": len(history), "best_epoch": int(np.argmin(history)) + 1 if history else 0}
    judged = held if len(held) else fit
    errors = {name: flow_errors(model, judged) for name, model in (("mlp", mlp), ("planar", planar), ("camera", lens))}
    for name, model in (("mlp", mlp), ("planar", planar), ("camera", lens)):
        metrics[name] = {"train_rms": flow_rms(model, fit), "held_out_rms": math.sqrt(float(errors[name].mean()))}
    metrics["camera"].update({"model": lens.model, "found": lens.settings(), "profile": profile_figures(nominal)})
    default = default_fit(errors)
    return InteractionModel(mlp, planar, default, tuple(rec.resolution), rec.camera, metrics,
                            coverage(fit.u, rec.resolution), lens, dict(rec.truth))


def flow_errors(model: Mlp | Planar | LensFit, samples: FlowSamples, chunk: int = 65536) -> np.ndarray:
    """``||L_e(u) w - f||^2`` (px^2) of each sample, ``chunk`` samples at a time (the MLP's activations for all of
    them at once would take gigabytes); a pixel the model gives no matrix for (the lens fit's where it sees no
    floor) predicts no flow."""
    out = np.empty(len(samples))
    for start in range(0, len(samples), chunk):
        rows = slice(start, start + chunk)
        predicted = np.einsum("nrc,nc->nr", np.nan_to_num(model.matrices(samples.u[rows]), nan=0.0), samples.w[rows])
        out[rows] = np.sum((predicted - samples.f[rows]) ** 2, axis=1)
    return out


def flow_rms(model: Mlp | Planar | LensFit, samples: FlowSamples) -> float:
    """Root mean square (px) of ``||L_e(u) w - f||`` over ``samples``."""
    return math.sqrt(float(flow_errors(model, samples).mean())) if len(samples) else float("nan")


def default_fit(errors: dict[str, np.ndarray]) -> str:
    """The fit to steer by, from each fit's squared flow errors on the same held-out samples: the first of
    PREFERENCE that explains them not significantly worse than the best (a paired comparison: the mean of the
    differences within SIGNIFICANCE standard errors of it). Flows a few tenths of a pixel long under as much
    noise leave fits that are right where the floor was seen and wrong beyond it (the MLP) tied with fits
    that follow the optics everywhere (the lens fit); a tie goes to the structured fit."""
    best = min(errors, key=lambda name: float(errors[name].mean()))
    for name in PREFERENCE:
        if name not in errors or not len(errors[name]):
            continue
        difference = errors[name] - errors[best]
        spread = float(difference.std()) / math.sqrt(len(difference))
        if float(difference.mean()) <= SIGNIFICANCE * spread:
            return name
    return best


def coverage(u: np.ndarray, resolution: tuple[int, int]) -> np.ndarray:
    """Samples per cell of COVERAGE_CELLS over the image."""
    width, height = resolution
    cols, rows = COVERAGE_CELLS
    i = np.clip((u[:, 1] / height * rows).astype(int), 0, rows - 1)
    j = np.clip((u[:, 0] / width * cols).astype(int), 0, cols - 1)
    return np.bincount(i * cols + j, minlength=rows * cols).reshape(rows, cols)


def _split(samples: FlowSamples, frames: int, settings: TrainSettings) -> tuple[FlowSamples, FlowSamples]:
    """Training and held-out samples: a seeded share of blocks of BLOCK_FRAMES frames held out."""
    blocks = max(1, math.ceil(frames / BLOCK_FRAMES))
    rng = np.random.default_rng(settings.seed)
    held_blocks = rng.permutation(blocks)[:max(1, round(settings.held_out * blocks))] if blocks > 1 else []
    held = np.isin(samples.frame // BLOCK_FRAMES, held_blocks)
    return samples.take(~held), samples.take(held)


def _scales(samples: FlowSamples, resolution: tuple[int, int]) -> Scales:
    width, height = resolution
    w_scale = np.sqrt(np.mean(samples.w**2, axis=0))
    if not (w_scale > 0).all():
        moved = "drove" if w_scale[0] == 0 else "turned"
        raise MsliceError(f"the robot never {moved} during the recording: that column of the interaction matrix "
                          "cannot be learned")
    f_scale = float(np.sqrt(np.mean(samples.f**2)))
    return Scales(np.array([width / 2, height / 2]), max(width, height) / 2, w_scale, f_scale or 1.0)


def _planar_basis(x: np.ndarray) -> np.ndarray:
    """(n, 2, 8): each column's field at normalised pixels ``x`` (n, 2) per coefficient."""
    u, v = x[:, 0], x[:, 1]
    one, zero = np.ones_like(u), np.zeros_like(u)
    return np.stack([np.stack([one, u, v, zero, zero, zero, u * u, u * v], axis=1),
                     np.stack([zero, zero, zero, one, u, v, u * v, v * v], axis=1)], axis=1)


def _cubic_basis(x: np.ndarray) -> np.ndarray:
    """(n, 2, 20): a field of cubic polynomials of each pixel axis (the latency search's flexible model)."""
    u, v = x[:, 0], x[:, 1]
    monomials = np.stack([u**i * v**j for i in range(4) for j in range(4 - i)], axis=1)
    zero = np.zeros_like(monomials)
    return np.stack([np.concatenate([monomials, zero], axis=1), np.concatenate([zero, monomials], axis=1)], axis=1)


def _least_squares(basis, samples: FlowSamples, scales: Scales, chunk: int = 200_000) -> tuple[np.ndarray, float]:
    """Coefficients (2, k) of a field linear in them, each column scaled by the motion, and the residual's sum
    of squares (px^2, normalised)."""
    k = None
    gram = rhs = None
    ff = 0.0
    for start in range(0, len(samples), chunk):
        part = samples.take(slice(start, start + chunk))
        phi = basis(scales.pixels(part.u))
        k = phi.shape[2]
        w = part.w / scales.w_scale
        design = np.concatenate([phi * w[:, None, 0:1], phi * w[:, None, 1:2]], axis=2).reshape(-1, 2 * k)
        target = (part.f / scales.f_scale).reshape(-1)
        gram = design.T @ design if gram is None else gram + design.T @ design
        rhs = design.T @ target if rhs is None else rhs + design.T @ target
        ff += float(target @ target)
    solution = np.linalg.lstsq(gram, rhs, rcond=None)[0]
    return solution.reshape(2, k), ff - float(solution @ rhs)


def fit_planar(samples: FlowSamples, scales: Scales) -> Planar:
    """The structured fit (see the module)."""
    coefficients, _ = _least_squares(_planar_basis, samples, scales)
    return Planar(coefficients, scales)


def estimate_delay(rec: Recording) -> float:
    """The shift (s) of the velocity log against the frame stamps that explains the flow best: a grid of one frame
    over DELAY_RANGE, then a parabola through the best and its neighbours."""
    step = float(np.median(np.diff(rec.t))) if rec.frames > 1 else 0.0
    if step <= 0:
        return 0.0
    grid = np.arange(DELAY_RANGE[0], DELAY_RANGE[1] + 0.5 * step, step)
    probe = flow_samples(rec, 0.0)
    if len(probe) < MIN_SAMPLES:
        return 0.0
    probe = probe.take(np.unique(np.linspace(0, len(probe) - 1, min(DELAY_SAMPLES, len(probe))).astype(int)))
    scales = _scales(probe, rec.resolution)

    def misfit(delay: float) -> float:
        shifted = FlowSamples(probe.u, probe.f, motion(rec, probe.frame, delay), probe.frame)
        return _least_squares(_cubic_basis, shifted, scales)[1]

    values = np.array([misfit(d) for d in grid])
    best = int(np.argmin(values))
    if 0 < best < len(grid) - 1:
        a, b, c = values[best - 1:best + 2]
        bend = a - 2 * b + c
        if bend > 0:
            return float(grid[best] + 0.5 * step * (a - c) / bend)
    return float(grid[best])


def _forward(weights, biases, x):
    """Activations of every layer, the last the MLP's output (n, 4)."""
    out = [x]
    for k, (w, b) in enumerate(zip(weights, biases)):
        z = out[-1] @ w + b
        out.append(np.maximum(z, 0.0) if k < len(weights) - 1 else z)
    return out


def fit_mlp(fit: FlowSamples, held: FlowSamples, scales: Scales, settings: TrainSettings, report=None
            ) -> tuple[Mlp, list[float]]:
    """The paper's MLP (see the module): the weights of the epoch with the least held-out loss, and that loss
    (normalised) after each epoch."""
    rng = np.random.default_rng(settings.seed)
    x = scales.pixels(fit.u).astype(np.float32)
    w = (fit.w / scales.w_scale).astype(np.float32)
    f = (fit.f / scales.f_scale).astype(np.float32)
    sizes = (2, *HIDDEN, 4)
    weights = [rng.normal(0.0, math.sqrt(2.0 / a), (a, b)).astype(np.float32) for a, b in zip(sizes[:-1], sizes[1:])]
    biases = [np.zeros(b, dtype=np.float32) for b in sizes[1:]]
    # Start from the best constant matrix, so that training learns how it varies over the image.
    weights[-1] *= 0.01
    biases[-1] = _constant_matrix(w, f).astype(np.float32)
    params = weights + biases
    first = [np.zeros_like(p) for p in params]
    second = [np.zeros_like(p) for p in params]
    held_x = scales.pixels(held.u).astype(np.float32)
    held_w = (held.w / scales.w_scale).astype(np.float32)
    held_f = (held.f / scales.f_scale).astype(np.float32)
    best, best_params, history, steps = math.inf, [p.copy() for p in params], [], 0
    for epoch in range(settings.epochs):
        rate = settings.learning_rate * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * epoch / settings.epochs)))
        order = rng.permutation(len(x))
        for start in range(0, len(order), settings.batch):
            rows = order[start:start + settings.batch]
            grads = _gradients(weights, biases, x[rows], w[rows], f[rows])
            steps += 1
            for p, g, m, v in zip(params, grads, first, second):
                m *= 0.9
                m += 0.1 * g
                v *= 0.999
                v += 0.001 * g * g
                p -= rate * (m / (1 - 0.9**steps)) / (np.sqrt(v / (1 - 0.999**steps)) + ADAM_EPSILON)
        loss = _loss(weights, biases, held_x, held_w, held_f) if len(held_x) else _loss(weights, biases, x, w, f)
        history.append(loss)
        if report is not None:
            report("training the MLP", epoch + 1, settings.epochs)
        if loss < best:
            best, best_params = loss, [p.copy() for p in params]
        elif epoch + 1 - (int(np.argmin(history)) + 1) >= settings.patience:
            break
    n = len(weights)
    return Mlp(tuple(p.astype(np.float64) for p in best_params[:n]), tuple(p.astype(np.float64) for p in best_params[n:]),
               scales), history


def _constant_matrix(w: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The one matrix (flattened, 4) that best maps the motions to the flows."""
    ww = w.astype(np.float64)
    gram = ww.T @ ww
    return np.linalg.lstsq(gram, ww.T @ f.astype(np.float64), rcond=None)[0].T.reshape(-1)


def _loss(weights, biases, x, w, f, chunk: int = 65536) -> float:
    total = 0.0
    for start in range(0, len(x), chunk):
        out = _forward(weights, biases, x[start:start + chunk])[-1].reshape(-1, 2, 2)
        r = np.einsum("nrc,nc->nr", out, w[start:start + chunk]) - f[start:start + chunk]
        total += float(np.sum(r.astype(np.float64) ** 2))
    return total / len(x)


def _gradients(weights, biases, x, w, f):
    """Gradients of the batch's loss mean ||L(x) w - f||^2 by every weight, then every bias."""
    acts = _forward(weights, biases, x)
    out = acts[-1].reshape(-1, 2, 2)
    residual = np.einsum("nrc,nc->nr", out, w) - f
    delta = (2.0 / len(x)) * (residual[:, :, None] * w[:, None, :]).reshape(-1, 4)
    grad_w, grad_b = [None] * len(weights), [None] * len(weights)
    for k in range(len(weights) - 1, -1, -1):
        grad_w[k] = acts[k].T @ delta
        grad_b[k] = delta.sum(axis=0)
        if k:
            delta = (delta @ weights[k].T) * (acts[k] > 0)
    return grad_w + grad_b


GRID = (33, 25)
"""Grid points across and down the central 90 % of the image at which a model is compared with the truth."""

CENTRAL = 0.9
"""Share of the image (on each axis, about its centre) the comparison covers."""

COVERED = 20
"""Training samples a coverage cell needs for its grid points to be compared."""


def truth_errors(model: InteractionModel, truth, fit: str | None = None) -> dict:
    """How far ``model`` is from the true interaction matrix of camera ``truth`` (a
    :class:`~mslice.camera.model.Camera`): the relative Frobenius error of ``L_e`` with its columns weighted by
    the recording's typical motion per frame, over a grid of the central 90 % of the image where the floor is seen
    and training saw it. Median, 90th percentile and largest, and the share of the grid compared."""
    return truth_errors_at(model, truth, fit)[2]


def truth_errors_at(model: InteractionModel, truth, fit: str | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """:func:`truth_errors` with the grid points compared (k, 2) and the error at each."""
    width, height = model.resolution
    lo, hi = 0.5 - CENTRAL / 2, 0.5 + CENTRAL / 2
    u, v = np.meshgrid(np.linspace(lo, hi, GRID[0]) * width, np.linspace(lo, hi, GRID[1]) * height)
    pixels = np.column_stack([u.ravel(), v.ravel()])
    cols, rows = COVERAGE_CELLS
    cell = (np.clip((pixels[:, 1] / height * rows).astype(int), 0, rows - 1),
            np.clip((pixels[:, 0] / width * cols).astype(int), 0, cols - 1))
    true = truth.interaction(pixels)
    compared = (model.coverage[cell] >= COVERED) & np.isfinite(true).all(axis=(1, 2))
    if not compared.any():
        nan = float("nan")
        return np.zeros((0, 2)), np.zeros(0), {"median": nan, "p90": nan, "max": nan, "compared": 0.0}
    weight = model.mlp.scales.w_scale[None, None, :]
    learned = np.nan_to_num(model.matrices(pixels[compared], fit), nan=0.0) * weight
    exact = true[compared] * weight
    error = np.linalg.norm(learned - exact, axis=(1, 2)) / np.linalg.norm(exact, axis=(1, 2))
    return pixels[compared], error, {"median": float(np.median(error)), "p90": float(np.percentile(error, 90)),
                                     "max": float(error.max()), "compared": float(compared.mean())}


COLUMN_GRID = (81, 61)
"""Grid points across and down the whole image at which each column of a model is compared with the truth."""


def column_errors(model: InteractionModel, truth, fit: str | None, reach: float) -> dict:
    """How far each column of ``model`` (v and omega, each relative to its own true norm) is from camera
    ``truth``'s, over every pixel of a grid of the whole image that sees the floor within ``reach`` mm of the
    robot's centre, trained there or not: median and 90th percentile of each, and how many pixels."""
    width, height = model.resolution
    u, v = np.meshgrid(np.linspace(0, width, COLUMN_GRID[0]), np.linspace(0, height, COLUMN_GRID[1]))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    floor = truth.floor_points(pixels)
    near = np.isfinite(floor).all(axis=1)
    near[near] = np.linalg.norm(floor[near], axis=1) <= reach
    exact = truth.interaction(pixels[near])
    seen = np.isfinite(exact).all(axis=(1, 2))
    exact = exact[seen]
    learned = np.nan_to_num(model.matrices(pixels[near][seen], fit), nan=0.0)
    out = {"pixels": int(len(exact))}
    for column, name in enumerate(("v", "omega")):
        error = np.linalg.norm(learned[:, :, column] - exact[:, :, column], axis=1) / np.linalg.norm(
            exact[:, :, column], axis=1)
        out[name] = ({"median": float(np.median(error)), "p90": float(np.percentile(error, 90))} if len(error)
                     else {"median": float("nan"), "p90": float("nan")})
    return out
