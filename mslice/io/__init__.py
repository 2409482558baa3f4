"""Files: reading mesh files and job directories, writing them whole or not at all.

files (all-or-nothing writing, JSON), meshfile (STL, OBJ, PLY, 3MF), jobdir
(what a job directory holds after each command), readback and schema (reading
it back as input), summary (job.json's content), schedules (the controller's
CSV files), gcode (the only G-code writer), preview (the pictures), video
(the projector's MP4, encoded by ffmpeg).
"""

from .files import dumps_json, write_file, write_files, write_job_dir
from .jobdir import calibration_files, job_files, pattern_job_files, plan_job_files, previous_files, walls_document
from .meshfile import read_mesh
from .readback import StoredPlan, read_job, read_plan, read_walls
from .schedules import SCHEDULE_RESOLUTION, quantize, read_schedule, read_track, schedule_csv, track_csv

__all__ = ["dumps_json", "write_file", "write_files", "write_job_dir", "calibration_files", "job_files",
           "pattern_job_files", "plan_job_files", "previous_files", "walls_document", "read_mesh", "StoredPlan",
           "read_job", "read_plan", "read_walls", "SCHEDULE_RESOLUTION", "quantize",
           "read_schedule", "read_track", "schedule_csv", "track_csv"]
