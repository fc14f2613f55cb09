"""The line map: every registered run of a line, per rail on one milepost grid, and the fused profile.

:mod:`trackcal.linemap.snapshot` is what every reader of a map (commands,
report, the interactive line view) consumes; the store writes and reads it.
"""
