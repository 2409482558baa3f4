"""Learning-based visual servoing: the calibration run, recordings of the dots the camera tracks, and learning
the interaction matrix from them (docs/lbvs.md)."""

from .recording import FlowSamples, Imperfections, Recording, flow_samples, synthesize, tracked
from .run import STYLES, CalibrationRun, calibration_run, poses_at
from .learn import FITS, InteractionModel, TrainSettings, estimate_delay, train, truth_errors

__all__ = ["FlowSamples", "Imperfections", "Recording", "flow_samples", "synthesize", "tracked", "STYLES",
           "CalibrationRun", "calibration_run", "poses_at", "FITS", "InteractionModel", "TrainSettings",
           "estimate_delay", "train", "truth_errors"]
