"""The calibration files (docs/lbvs.md): a calibration run's folder, recordings, learned models, velocity logs.

NPZ files are written byte for byte the same for the same content (fixed
zip timestamps, no pickles) and read back as input: every array's name,
type, shape and values are checked, and a refusal is one line naming the
file and what is wrong.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from tokenize import TokenError
from pathlib import Path

import numpy as np

from ... import __version__
from ...constants import NO_TURN
from ...errors import MsliceError
from ...lbvs.recording import Recording
from ...lbvs.run import CalibrationRun
from ...lbvs.track import opencv
from ...lbvs.learn import COVERAGE_CELLS, FITS, HIDDEN, InteractionModel, Mlp, Planar, Scales
from ...lbvs.lens import NAMES as LENS_NAMES, LensFit
from ...motion.timing import Trajectory
from ...profile import Profile, profile_from_dict
from ...settings import LENS_MODELS
from ..files import input_bytes
from ..files import load_json
from .schedules import csv_finite, csv_numbers, csv_rows, first_bad, profile_twist, read_schedule, schedule_csv
from .job import profile_entry

RECORDING_FORMAT = "mslice.lbvs.recording"
MODEL_FORMAT = "mslice.lbvs.model"
RUN_FORMAT = "mslice.lbvs.run"
LBVS_VERSION = 1
"""The version of the calibration run's and the recording's formats; a reader refuses any other."""

MODEL_VERSION = 2
"""The version of the learned model's format (2: with the lens fit); a reader refuses any other."""

LARGEST_SPEED = 10_000.0
"""mm/s. No floor robot's measured speed is larger: a recording that says so is damaged."""

LARGEST_TURN = 100.0
"""rad/s. Likewise for turn rates."""

LARGEST_TIME = 1e7
"""s. Likewise for times (115 days)."""

RUN_SCHEDULE = "run.schedule.csv"
RUN_JSON = "run.json"
RUN_PATTERN = "pattern"
"""The calibration run folder's files: the schedule, what it is, and the dot pattern (PATTERN.png, PATTERN.csv)."""

LOG_NAMES = ("t", "v", "omega")
"""A velocity log's columns: time (s), measured speed (mm/s), measured turn rate (rad/s)."""

DOT_NAMES = ("dot", "floor_x", "floor_y", "pixel_x", "pixel_y", "red", "green", "blue")
"""A calibration pattern table's columns (``mslice calib-pattern``)."""


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An uncompressed NPZ of ``arrays`` whose bytes depend on nothing but them."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arrays[name]), allow_pickle=False)
            archive.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), member.getvalue())
    return buffer.getvalue()


def _read_npz(path: Path, fmt: str, what: str) -> tuple[dict, dict[str, np.ndarray]]:
    """The metadata and arrays of one of our NPZ files; its format and version checked. Members are read as plain
    arrays only: one that holds objects (pickled data, which mslice never writes) is refused as not ours."""
    content = input_bytes(path, what)
    if not content.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise MsliceError(f"{path}: not an mslice {what} (not an NPZ archive)")
    arrays = {}
    try:
        with zipfile.ZipFile(io.BytesIO(content)) as archive:
            for info in archive.infolist():
                name = info.filename.removesuffix(".npy")
                if name == info.filename or name in arrays:
                    raise MsliceError(f"{path}: not an mslice {what} (member '{info.filename}' is not an array of its "
                                      "own)")
                with archive.open(info) as stream:
                    arrays[name] = _member_array(stream, info.file_size)
    except (OSError, ValueError, SyntaxError, TokenError, zipfile.BadZipFile, EOFError, KeyError, RuntimeError,
            NotImplementedError) as exc:
        raise MsliceError(f"{path}: not an mslice {what} ({exc})") from None
    if "meta" not in arrays or arrays["meta"].dtype.kind != "U" or arrays["meta"].ndim:
        raise MsliceError(f"{path}: not an mslice {what} (no metadata)")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except ValueError:
        raise MsliceError(f"{path}: not an mslice {what} (its metadata is not JSON)") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise MsliceError(f"{path}: not an mslice {what}")
    version = MODEL_VERSION if fmt == MODEL_FORMAT else LBVS_VERSION
    if meta.get("version") != version:
        raise MsliceError(f"{path}: {what} format version {meta.get('version')!r}, this mslice reads {version}"
                          + ("; train it again" if fmt == MODEL_FORMAT else ""))
    return meta, arrays


def _member_array(stream, size: int) -> np.ndarray:
    """One .npy member of an archive, read as plain data: its header checked against the member's ``size`` before
    anything is allocated, objects (pickled data, which mslice never writes) refused."""
    version = np.lib.format.read_magic(stream)
    if version not in ((1, 0), (2, 0)):
        raise ValueError(f"array format version {version}")
    read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read_header(stream)
    if dtype.hasobject:
        raise ValueError("it holds objects, which mslice never writes")
    count = math.prod(shape)
    if count * dtype.itemsize > size or (count and not dtype.itemsize):
        raise ValueError(f"an array of shape {shape} does not fit in its {size} bytes")
    data = stream.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise ValueError("an array is cut short")
    return np.frombuffer(data, dtype=dtype, count=count).reshape(shape, order="F" if fortran else "C").copy()


def _array(path: Path, arrays: dict, name: str, kind: str, shape: tuple, finite: bool = True) -> np.ndarray:
    """Array ``name``: of ``kind`` (numpy kind letters), of ``shape`` (None: any length there), values finite."""
    if name not in arrays:
        raise MsliceError(f"{path}: {name} is missing")
    a = arrays[name]
    if a.dtype.kind not in kind:
        raise MsliceError(f"{path}: {name} holds {a.dtype} values, not {'whole numbers' if kind == 'iu' else 'numbers'}")
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = " x ".join("n" if s is None else str(s) for s in shape)
        raise MsliceError(f"{path}: {name} has shape {' x '.join(map(str, a.shape)) or 'scalar'}, not {want}")
    if finite and a.dtype.kind == "f" and not np.isfinite(a).all():
        index = tuple(int(i) for i in np.unravel_index(int(np.flatnonzero(~np.isfinite(a.reshape(-1)))[0]), a.shape))
        raise MsliceError(f"{path}: {name}{list(index)} is {a[index]}, not a finite number")
    return a


def _resolution(path: Path, meta: dict) -> tuple[int, int]:
    res = meta.get("resolution")
    if not (isinstance(res, list) and len(res) == 2 and all(isinstance(v, int) and 0 < v <= 100_000 for v in res)):
        raise MsliceError(f"{path}: resolution is {res!r}, not [width, height] in pixels")
    return res[0], res[1]


def _truth(path: Path, meta: dict) -> dict:
    truth = meta.get("truth", {})
    if not isinstance(truth, dict):
        raise MsliceError(f"{path}: truth is {truth!r}, not a table")
    if truth:
        truth_profile(truth, str(path))
    return truth


def truth_profile(truth: dict, origin: str) -> Profile | None:
    """The profile a synthetic recording (or a model trained on one) was made with; None for a real one."""
    if not truth:
        return None
    if "profile" not in truth:
        raise MsliceError(f"{origin}: truth has no profile")
    return profile_from_dict(truth["profile"], f"{origin} (truth)")


def recording_bytes(rec: Recording) -> bytes:
    """The recording as an NPZ (docs/lbvs.md)."""
    meta = {"format": RECORDING_FORMAT, "version": LBVS_VERSION, "mslice_version": __version__, "camera": rec.camera,
            "resolution": list(rec.resolution), "source": rec.source, "truth": rec.truth}
    return npz_bytes({"meta": np.array(json.dumps(meta, sort_keys=True)), "t": rec.t, "v": rec.v, "omega": rec.omega,
                      "frame": rec.frame.astype(np.int64), "dot": rec.dot.astype(np.int64), "u": rec.u,
                      "log_t": rec.log_t, "log_v": rec.log_v, "log_omega": rec.log_omega})


def read_recording(path: Path) -> Recording:
    """A recording written by ``mslice lbvs synth`` or ``track``, checked as input."""
    what = "calibration recording"
    meta, arrays = _read_npz(path, RECORDING_FORMAT, what)
    t = _array(path, arrays, "t", "f", (None,))
    frames = len(t)
    if frames < 2:
        raise MsliceError(f"{path}: {frames} frame(s): a recording needs at least two")
    v, omega = (_array(path, arrays, name, "f", (frames,)) for name in ("v", "omega"))
    frame = _array(path, arrays, "frame", "iu", (None,))
    dot = _array(path, arrays, "dot", "iu", (len(frame),))
    u = _array(path, arrays, "u", "f", (len(frame), 2))
    log_t = _array(path, arrays, "log_t", "f", (None,))
    log_v, log_omega = (_array(path, arrays, name, "f", (len(log_t),)) for name in ("log_v", "log_omega"))
    _increasing(path, t, "t")
    _increasing(path, log_t, "log_t")
    for name, values, unit, largest in (("t", t, "s", LARGEST_TIME), ("log_t", log_t, "s", LARGEST_TIME),
                                        ("v", v, "mm/s", LARGEST_SPEED), ("log_v", log_v, "mm/s", LARGEST_SPEED),
                                        ("omega", omega, "rad/s", LARGEST_TURN),
                                        ("log_omega", log_omega, "rad/s", LARGEST_TURN)):
        beyond = np.flatnonzero(np.abs(values) > largest)
        if len(beyond):
            i = int(beyond[0])
            raise MsliceError(f"{path}: {name}[{i}] is {values[i]:g} {unit}, beyond any robot's ({largest:g} {unit})")
    if len(log_t) < 2:
        raise MsliceError(f"{path}: the velocity log has {len(log_t)} row(s), it needs at least two")
    if len(frame) and (frame.min() < 0 or frame.max() >= frames):
        raise MsliceError(f"{path}: frame holds {int(frame.min())}..{int(frame.max())}, outside the {frames} frames")
    if len(frame) > 1 and (np.diff(frame) < 0).any():
        raise MsliceError(f"{path}: frame is not in order (observations are stored frame by frame)")
    if len(dot) and dot.min() < 0:
        raise MsliceError(f"{path}: dot ids are whole numbers from 0 up, found {int(dot.min())}")
    same = np.flatnonzero((np.diff(frame) == 0) & (np.diff(dot) == 0)) if len(frame) > 1 else []
    if len(same):
        raise MsliceError(f"{path}: dot {int(dot[same[0]])} is seen twice in frame {int(frame[same[0]])}")
    width, height = _resolution(path, meta)
    outside = (u[:, 0] < 0) | (u[:, 0] > width) | (u[:, 1] < 0) | (u[:, 1] > height)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise MsliceError(f"{path}: dot {int(dot[i])} in frame {int(frame[i])} is at pixel ({u[i, 0]:g}, {u[i, 1]:g}), "
                          f"outside the {width} x {height} image")
    source = meta.get("source")
    if source not in ("synth", "track"):
        raise MsliceError(f"{path}: source is {source!r}, not 'synth' or 'track'")
    camera = meta.get("camera")
    if not isinstance(camera, str):
        raise MsliceError(f"{path}: camera is {camera!r}, not a name")
    return Recording(t, v, omega, frame.astype(np.int64), dot.astype(np.int64), u, log_t, log_v, log_omega,
                     (width, height), camera, source, _truth(path, meta))


def _increasing(path: Path, values: np.ndarray, name: str) -> None:
    back = np.flatnonzero(np.diff(values) <= 0)
    if len(back):
        i = int(back[0]) + 1
        raise MsliceError(f"{path}: {name}[{i}] = {values[i]:g} s is not after {name}[{i - 1}] = {values[i - 1]:g} s")


def model_bytes(model: InteractionModel) -> bytes:
    """The learned model as an NPZ (docs/lbvs.md)."""
    meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "mslice_version": __version__, "camera": model.camera,
            "resolution": list(model.resolution), "default": model.default, "metrics": model.metrics,
            "truth": model.truth, "hidden": list(HIDDEN), "lens_model": model.lens.model}
    s = model.mlp.scales
    arrays = {"meta": np.array(json.dumps(meta, sort_keys=True)), "centre": s.centre, "scale": np.array(s.scale),
              "w_scale": s.w_scale, "f_scale": np.array(s.f_scale), "planar": model.planar.coefficients,
              "coverage": model.coverage.astype(np.int64), "lens": model.lens.parameters,
              "lens_angle": np.array(model.lens.largest)}
    for k, (w, b) in enumerate(zip(model.mlp.weights, model.mlp.biases)):
        arrays[f"weight{k}"], arrays[f"bias{k}"] = w, b
    return npz_bytes(arrays)


def read_model(path: Path) -> InteractionModel:
    """A model written by ``mslice lbvs train``, checked as input."""
    meta, arrays = _read_npz(path, MODEL_FORMAT, "LBVS model")
    sizes = (2, *HIDDEN, 4)
    weights = tuple(_array(path, arrays, f"weight{k}", "f", (a, b)) for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])))
    biases = tuple(_array(path, arrays, f"bias{k}", "f", (b,)) for k, b in enumerate(sizes[1:]))
    centre = _array(path, arrays, "centre", "f", (2,))
    scale = float(_array(path, arrays, "scale", "f", ()))
    w_scale = _array(path, arrays, "w_scale", "f", (2,))
    f_scale = float(_array(path, arrays, "f_scale", "f", ()))
    if scale <= 0 or f_scale <= 0 or (w_scale <= 0).any():
        raise MsliceError(f"{path}: the normalisation scales must be positive")
    planar = _array(path, arrays, "planar", "f", (2, 8))
    cover = _array(path, arrays, "coverage", "iu", (COVERAGE_CELLS[1], COVERAGE_CELLS[0]))
    default = meta.get("default")
    if default not in FITS:
        raise MsliceError(f"{path}: default is {default!r}, not one of {', '.join(FITS)}")
    if not isinstance(meta.get("metrics"), dict) or not isinstance(meta.get("camera"), str):
        raise MsliceError(f"{path}: not an mslice LBVS model (metrics or camera missing)")
    scales = Scales(centre, scale, w_scale, f_scale)
    resolution = _resolution(path, meta)
    return InteractionModel(Mlp(weights, biases, scales), Planar(planar, scales), default, resolution, meta["camera"],
                            meta["metrics"], cover, _lens(path, meta, arrays, resolution), _truth(path, meta))


def _lens(path: Path, meta: dict, arrays: dict, resolution: tuple[int, int]) -> LensFit:
    """The model's lens fit: a lens family mslice models, positive focal lengths, a camera above the floor, a lens
    angle its family can have."""
    model = meta.get("lens_model")
    if model not in LENS_MODELS:
        raise MsliceError(f"{path}: lens_model is {model!r}, not one of {', '.join(LENS_MODELS)}")
    p = _array(path, arrays, "lens", "f", (len(LENS_NAMES),))
    largest = float(_array(path, arrays, "lens_angle", "f", ()))
    if p[0] <= 0 or p[1] <= 0:
        raise MsliceError(f"{path}: the lens fit's focal lengths are {p[0]:g} and {p[1]:g} px; they must be positive")
    if p[10] <= 0:
        raise MsliceError(f"{path}: the lens fit's camera stands {p[10]:g} mm above the floor; it must stand above it")
    if not 0 < largest < (math.pi if model == "fisheye" else math.pi / 2 + NO_TURN):
        raise MsliceError(f"{path}: lens_angle is {largest:g} rad, which a {model} lens cannot take in")
    return LensFit(model, resolution, p, largest)


def run_files(run: CalibrationRun, profile: Profile, seed: int, dots: int, dot_radius: float,
              pattern: tuple[bytes, bytes]) -> dict[str, bytes]:
    """The calibration run's folder: its schedule, run.json and the dot pattern for the projector (``dots`` dots
    of ``dot_radius`` mm on the floor)."""
    out = io.BytesIO()
    schedule_csv(run.trajectory, profile_twist(profile))(out)
    doc = {"format": RUN_FORMAT, "version": LBVS_VERSION, "mslice_version": __version__, "style": run.style,
           "seed": seed, "duration": round(run.duration, 6), "dots": dots, "dot_radius": round(dot_radius, 4),
           "commands": [{"v": round(float(v), 6), "omega": round(float(w), 7), "reached": round(float(t), 6)}
                        for (v, w), t in zip(run.commands, run.reached)],
           "profile": profile_entry(profile)}
    table, image = pattern
    return {RUN_SCHEDULE: out.getvalue(), RUN_JSON: (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode(),
            RUN_PATTERN + ".csv": table, RUN_PATTERN + ".png": image}


def read_run(folder: Path) -> tuple[Profile, Trajectory, np.ndarray, dict]:
    """A calibration run's folder: its profile, schedule, the floor positions (n, 2) of the pattern's dots, and
    run.json."""
    doc = load_json(folder / RUN_JSON, "calibration run description",
                    f"{folder}: not a calibration run folder (no {RUN_JSON}; make one with mslice lbvs plan)")
    if not isinstance(doc, dict) or doc.get("format") != RUN_FORMAT:
        raise MsliceError(f"{folder / RUN_JSON}: not an mslice calibration run")
    if doc.get("version") != LBVS_VERSION:
        raise MsliceError(f"{folder / RUN_JSON}: format version {doc.get('version')!r}, this mslice reads {LBVS_VERSION}")
    if "profile" not in doc:
        raise MsliceError(f"{folder / RUN_JSON}: profile is missing")
    profile = profile_from_dict(doc["profile"], str(folder / RUN_JSON))
    radius = doc.get("dot_radius")
    if not (isinstance(radius, (int, float)) and not isinstance(radius, bool) and 0 < radius < 1000):
        raise MsliceError(f"{folder / RUN_JSON}: dot_radius is {radius!r}, not a size in mm")
    run = read_schedule(folder / RUN_SCHEDULE, profile.robot.sample_rate, profile_twist(profile))
    return profile, run, read_dots(folder / (RUN_PATTERN + ".csv")), doc


def read_dots(path: Path) -> np.ndarray:
    """The floor positions (n, 2) mm of a calibration pattern's dots (``mslice calib-pattern``'s table)."""
    rows = csv_rows(path, DOT_NAMES, "calibration pattern table")
    numbers = csv_numbers(path, rows, DOT_NAMES, len(DOT_NAMES))
    csv_finite(path, numbers, DOT_NAMES)
    first_bad(path, numbers[:, 0] != np.arange(len(rows)), lambda i: f"dot is {numbers[i, 0]:g}, not {i}")
    first_bad(path, ((numbers[:, 5:] < 0) | (numbers[:, 5:] > 255) | (numbers[:, 5:] % 1 != 0)).any(axis=1),
              lambda i: "a colour is not a whole number from 0 to 255")
    return numbers[:, 1:3].copy()


def read_velocity_log(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot's velocity log (CSV ``t,v,omega``: s, mm/s, rad/s), times increasing."""
    rows = csv_rows(path, LOG_NAMES, "velocity log")
    numbers = csv_numbers(path, rows, LOG_NAMES, len(LOG_NAMES))
    csv_finite(path, numbers, LOG_NAMES)
    if len(rows) < 2:
        raise MsliceError(f"{path}: the velocity log has one row; it needs at least two")
    first_bad(path, np.concatenate([[False], np.diff(numbers[:, 0]) <= 0]),
              lambda i: f"t = {numbers[i, 0]:g} s is not after the row before ({numbers[i - 1, 0]:g} s)")
    for k, (unit, largest) in enumerate((("s", LARGEST_TIME), ("mm/s", LARGEST_SPEED), ("rad/s", LARGEST_TURN))):
        first_bad(path, np.abs(numbers[:, k]) > largest, lambda i: f"{LOG_NAMES[k]} is {numbers[i, k]:g} {unit}, "
                  f"beyond any robot's ({largest:g} {unit})")
    return numbers[:, 0].copy(), numbers[:, 1].copy(), numbers[:, 2].copy()


def velocity_log_csv(t: np.ndarray, v: np.ndarray, omega: np.ndarray) -> bytes:
    """A velocity log as ``read_velocity_log`` reads it."""
    lines = [",".join(LOG_NAMES)] + [f"{a:.6f},{b:.5f},{c:.7f}" for a, b, c in zip(t.tolist(), v.tolist(), omega.tolist())]
    return ("\n".join(lines) + "\n").encode("ascii")


def read_frames(path):
    """The frames of a video file, or of a folder of PNG images in name order (OpenCV reads either), every one of
    the first one's size."""
    cv2 = opencv()
    path = Path(path)
    size = None
    for k, (name, image) in enumerate(_images(cv2, path)):
        if size is None:
            size = image.shape[:2]
        elif image.shape[:2] != size:
            raise MsliceError(f"{name}: frame {k} is {image.shape[1]} x {image.shape[0]} px, but the first frame is "
                              f"{size[1]} x {size[0]} px")
        yield image


def _images(cv2, path: Path):
    """(where, image) of each frame: a folder's PNG files, or a video's frames."""
    if path.is_dir():
        names = sorted(p for p in path.iterdir() if p.suffix.lower() == ".png")
        if not names:
            raise MsliceError(f"{path}: no PNG frames in this folder")
        for name in names:
            image = cv2.imread(str(name), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise MsliceError(f"{name}: not a readable PNG image")
            yield name, image
        return
    if not path.exists():
        raise MsliceError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise MsliceError(f"{path}: the file is empty, not a video")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise MsliceError(f"{path}: OpenCV cannot open this as a video")
    try:
        while True:
            ok, image = capture.read()
            if not ok:
                break
            yield path, image
    finally:
        capture.release()


def video_rate(path) -> float | None:
    """The frame rate a video file states (None for a folder of frames, or a video that states none)."""
    cv2 = opencv()
    if Path(path).is_dir():
        return None
    capture = cv2.VideoCapture(str(path))
    try:
        rate = float(capture.get(cv2.CAP_PROP_FPS)) if capture.isOpened() else 0.0
    finally:
        capture.release()
    return rate if rate > 0 else None
