"""Sweeps: experiment files expanded into calibration cases, run resumably, locally or on a cluster."""
