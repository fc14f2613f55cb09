# A short day of service for the tests: a 900 m line with one station,
# two round trips (four passes), a depot standstill after the second pass.
# trackcal simulate tests/data/days/short-day.yaml --out DIR
name: short-day
seed: 7
line:
  crs: EPSG:23030
  start_milepost_m: 990
  anchor: {milepost_m: 1000.0, x: 747000.0, y: 4270000.0, azimuth_deg: 60.0}
  elements:
    - {type: straight, length_m: 300}
    - {type: clothoid, length_m: 30, to_radius_m: 300, turn: left}
    - {type: arc, length_m: 200, radius_m: 300, turn: left}
    - {type: clothoid, length_m: 30}
    - {type: straight, length_m: 380}
irregularity: {spectrum: german_low, shortest_m: 1.0, longest_m: 200.0, grid_step_m: 0.05}
defects:
  - {kind: cosine_dip, milepost_m: 1250, length_m: 10, depth_mm: 30, rail: left, label: dip-1250}
  - {kind: dipped_joint, milepost_m: 1600, length_m: 2.0, depth_mm: 12, rail: right, label: joint-1600}
speed:
  start_milepost_m: 1010
  end_milepost_m: 1910
  acceleration_m_per_s2: 1.0
  braking_m_per_s2: 1.0
  targets:
    - {from_m: 1010, speed_kmh: 45}
    - {from_m: 1300, speed_kmh: 35}
    - {from_m: 1560, speed_kmh: 50}
  stops:
    - {milepost_m: 1450, dwell_s: 15}
vehicle: {model: quarter_bogie}
simulation: {rate_hz: 1000}
accelerometers: {sample_rate_hz: 100, decimals: 5}
gps: {dropout_rate_per_s: 0.0}
reference: {milepost_m: 1500.0}
truth: {profile_step_m: 0.25}
day:
  round_trips: 2
  start_standstill_s: 60
  end_standstill_s: 60
  terminus_dwell_s: 90
  depot: {after_pass: 2, duration_s: 300}
  speed_scales: [1.0, 0.85]
  chunk_s: 300
