"""File formats, one module per family, each writing its bytes and reading them back as input.

mesh (STL, OBJ, PLY, 3MF in), job (job.json: its content and its checks),
schedules (the controller's schedule and pattern-track CSV files), gcode (the
only G-code writer), recordings (calibration runs, recordings, velocity logs,
interaction models), simulation (simulated runs and sim.json); csvtext (the
CSV writing they share).
"""
