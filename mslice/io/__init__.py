"""Files: the formats, the rendering and the job directory that composes them, written whole or not at all.

files (all-or-nothing writing, JSON in and out); formats/ (one module per
file family: mesh, job, schedules, G-code, recordings, simulation); render/
(pictures, the projector's video, the replay page); jobdir (what a job
directory holds after each command) and readback (reading it back as input).
"""

from .files import dumps_json, write_file, write_files, write_job_dir
from .formats.mesh import read_mesh
from .formats.schedules import SCHEDULE_RESOLUTION, quantize, read_schedule, read_track, schedule_csv, track_csv
from .jobdir import calibration_files, job_files, pattern_job_files, plan_job_files, previous_files, walls_document
from .readback import StoredPlan, read_job, read_plan, read_walls

__all__ = ["dumps_json", "write_file", "write_files", "write_job_dir", "calibration_files", "job_files",
           "pattern_job_files", "plan_job_files", "previous_files", "walls_document", "read_mesh", "StoredPlan",
           "read_job", "read_plan", "read_walls", "SCHEDULE_RESOLUTION", "quantize",
           "read_schedule", "read_track", "schedule_csv", "track_csv"]
