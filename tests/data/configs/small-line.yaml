# A small simulator config (360 m of line, 41 s at up to 45 km/h): the simulate tests and the fuzzing start from it.
name: small-test-line
seed: 11
line:
  start_milepost_m: 900.0
  anchor:
    milepost_m: 1000.0
    x: 720000.0
    y: 4260000.0
    azimuth_deg: 60.0
  elements:
  - type: straight
    length_m: 120.0
  - type: clothoid
    length_m: 30.0
    to_radius_m: 200.0
    turn: left
  - type: arc
    length_m: 80.0
    radius_m: 200.0
    turn: left
  - type: clothoid
    length_m: 30.0
  - type: straight
    length_m: 100.0
  heights:
  - milepost_m: 900.0
    height_m: 30.0
  - milepost_m: 1260.0
    height_m: 34.0
irregularity:
  spectrum: german_high
  grid_step_m: 0.05
defects:
- kind: cosine_dip
  milepost_m: 1050.0
  length_m: 6.0
  depth_mm: 8.0
  rail: left
track:
  stiffness_variation:
    rms_fraction: 0.1
    segment_m: 20.0
speed:
  start_milepost_m: 930.0
  end_milepost_m: 1200.0
  dwell_start_s: 2.0
  dwell_end_s: 2.0
  targets:
  - from_m: 930.0
    speed_kmh: 45.0
  - from_m: 1100.0
    speed_kmh: 30.0
vehicle:
  model: quarter_bogie
gps:
  dropout_rate_per_s: 0.05
