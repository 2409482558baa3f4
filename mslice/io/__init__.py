"""Files: the job directory, mesh files, schedules, G-code, job summary, previews."""
