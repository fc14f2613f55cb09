"""Calibration of the processing chain against a trolley survey."""
