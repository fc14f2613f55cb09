# A day of service on a 7 km synthetic tram line (8 stations), for
# benchmarks/bench_day.py and `trackcal simulate`: round trips between the
# termini, dwell at every station, a layover at each terminus (the reversal),
# an hour in the depot, a GPS outage in a tunnel mouth. Override
# day.round_trips for longer or shorter days (the benchmark does:
# 2 -> about 1 h, 11 -> about 5 h, 44 -> about 20 h).
name: day-service
seed: 20260314
line:
  crs: EPSG:23030
  start_milepost_m: 0
  anchor: {milepost_m: 0.0, x: 742000.0, y: 4265000.0, azimuth_deg: 40.0}
  elements:
    - {type: straight, length_m: 900}
    - {type: clothoid, length_m: 40, to_radius_m: 400, turn: right}
    - {type: arc, length_m: 300, radius_m: 400, turn: right}
    - {type: clothoid, length_m: 40}
    - {type: straight, length_m: 1200}
    - {type: clothoid, length_m: 30, to_radius_m: 200, turn: left}
    - {type: arc, length_m: 250, radius_m: 200, turn: left}
    - {type: clothoid, length_m: 30}
    - {type: straight, length_m: 1500}
    - {type: clothoid, length_m: 40, to_radius_m: 600, turn: left}
    - {type: arc, length_m: 400, radius_m: 600, turn: left}
    - {type: clothoid, length_m: 40}
    - {type: straight, length_m: 2400}
irregularity: {spectrum: german_low, shortest_m: 1.0, longest_m: 200.0, grid_step_m: 0.05}
defects:
  - {kind: cosine_dip, milepost_m: 1500, length_m: 12, depth_mm: 30, rail: left, label: dip-1500}
  - {kind: dipped_joint, milepost_m: 3300, length_m: 2.0, depth_mm: 12, rail: right, label: joint-3300}
  - {kind: step, milepost_m: 5200, depth_mm: 10, ramp_m: 0.3, runout_m: 12, rail: left, label: step-5200}
speed:
  start_milepost_m: 20
  end_milepost_m: 7100
  acceleration_m_per_s2: 1.0
  braking_m_per_s2: 1.0
  targets:
    - {from_m: 20, speed_kmh: 50}
    - {from_m: 900, speed_kmh: 65}
    - {from_m: 2450, speed_kmh: 45}
    - {from_m: 2800, speed_kmh: 70}
    - {from_m: 6000, speed_kmh: 55}
  stops:
    - {milepost_m: 820, dwell_s: 20}
    - {milepost_m: 1700, dwell_s: 20}
    - {milepost_m: 2600, dwell_s: 25}
    - {milepost_m: 3500, dwell_s: 20}
    - {milepost_m: 4300, dwell_s: 20}
    - {milepost_m: 5100, dwell_s: 30}
    - {milepost_m: 5900, dwell_s: 20}
    - {milepost_m: 6500, dwell_s: 20}
vehicle: {model: quarter_bogie}
simulation: {rate_hz: 1000}
accelerometers: {sample_rate_hz: 100, decimals: 5}
gps:
  dropout_rate_per_s: 0.002
  gaps:
    - {from_m: 4000, to_m: 4030}   # under a road bridge, every pass
reference: {milepost_m: 3500.0}
truth: {profile_step_m: 0.25}
day:
  round_trips: 2
  start_standstill_s: 300
  end_standstill_s: 300
  terminus_dwell_s: 120
  speed_scales: [1.0, 0.9]
  chunk_s: 1200
