format: run/1
name: tiny
vehicle:                 # m2_kg, k2_N_per_m, c2_N_s_per_m left out: defaults apply
  m1_kg: 130
  k1_N_per_m: 1.55e7     # PyYAML reads this as text; the reader must accept it
  wheelbase_m: 1.8
accelerometers:
  sample_rate_hz: 100
  units: m/s^2
  channels:
    az_a1_left: {axle: 1, rail: centre}
    az_a1_right: {axle: 1, rail: right}
    az_a2_left: {axle: 2, rail: left}
    az_a2_right: {axle: 2, rail: right}
survey:
  crs: EPSG:23030
reference:
  milepost_m: 40038.0
  x: 746916.579
  y: 4267605.150
  travel: increasing
