"""The jobs: process, calibrate, validate and the demo; typed inputs in, result objects out."""
