"""The testbed's files: strict TOML loading, the scenario schema and the calibration file.

Each module reads (and validates) one kind of file; nothing here simulates or filters.
"""
