# resolved simulator config: every default filled in
name: alicante-l1-hospital-vila-hiper-finestrat-sim
seed: 20250611
run_seed: null
started_utc: null
line:
  crs: EPSG:23030
  start_milepost_m: 37550.0
  anchor:
    milepost_m: 40038.0
    x: 747864.7
    y: 4270939.0
    azimuth_deg: 48.0
  elements:
  - type: straight
    length_m: 230.0
  - type: clothoid
    length_m: 40.0
    to_radius_m: 350.0
    turn: right
  - type: arc
    length_m: 180.0
    radius_m: 350.0
    turn: right
  - type: clothoid
    length_m: 40.0
    to_radius_m: null
    turn: null
  - type: straight
    length_m: 420.0
  - type: clothoid
    length_m: 30.0
    to_radius_m: 160.0
    turn: left
  - type: arc
    length_m: 150.0
    radius_m: 160.0
    turn: left
  - type: clothoid
    length_m: 30.0
    to_radius_m: null
    turn: null
  - type: straight
    length_m: 300.0
  - type: clothoid
    length_m: 35.0
    to_radius_m: 250.0
    turn: right
  - type: arc
    length_m: 260.0
    radius_m: 250.0
    turn: right
  - type: clothoid
    length_m: 35.0
    to_radius_m: null
    turn: null
  - type: straight
    length_m: 250.0
  - type: clothoid
    length_m: 30.0
    to_radius_m: 400.0
    turn: left
  - type: arc
    length_m: 200.0
    radius_m: 400.0
    turn: left
  - type: clothoid
    length_m: 30.0
    to_radius_m: null
    turn: null
  - type: straight
    length_m: 290.0
  heights:
  - milepost_m: 37550.0
    height_m: 62.0
  - milepost_m: 38200.0
    height_m: 71.5
  - milepost_m: 38900.0
    height_m: 58.0
  - milepost_m: 39500.0
    height_m: 66.0
  - milepost_m: 40100.0
    height_m: 79.0
irregularity:
  spectrum: german_low
  scale: 1.0
  shortest_m: 1.0
  longest_m: 200.0
  coherence: 0.8
  grid_step_m: 0.05
  roughness:
    rms_mm: 0.02
    shortest_m: 0.1
    longest_m: 1.0
    exponent: -3.0
defects:
- kind: cosine_dip
  milepost_m: 37880.0
  length_m: 8.0
  depth_mm: 5.0
  rail: left
  label: small-dip-37880
- kind: cosine_dip
  milepost_m: 38105.0
  length_m: 12.0
  depth_mm: 36.0
  rail: left
  label: deep-dip-38105
- kind: dipped_joint
  milepost_m: 38300.0
  length_m: 1.5
  depth_mm: 4.0
  rail: both
  label: joint-38300
- kind: dipped_joint
  milepost_m: 38520.0
  length_m: 2.0
  depth_mm: 11.0
  rail: right
  label: bad-joint-38520
- kind: cosine_dip
  milepost_m: 38800.0
  length_m: 20.0
  depth_mm: 10.0
  rail: right
  label: long-dip-38800
- kind: cosine_dip
  milepost_m: 39010.0
  length_m: 4.0
  depth_mm: 12.0
  rail: both
  label: short-dip-39010
- kind: step
  milepost_m: 39240.0
  depth_mm: 4.0
  ramp_m: 0.3
  runout_m: 8.0
  rail: right
  label: small-step-39240
- kind: step
  milepost_m: 39420.0
  depth_mm: 11.0
  ramp_m: 0.3
  runout_m: 15.0
  rail: left
  label: step-39420
- kind: dipped_joint
  milepost_m: 39620.0
  length_m: 1.2
  depth_mm: 5.0
  rail: left
  label: joint-39620
- kind: cosine_dip
  milepost_m: 39780.0
  length_m: 50.0
  depth_mm: 29.0
  rail: right
  label: long-sag-39780
track:
  stiffness_sections:
  - from_m: 38460.0
    to_m: 38670.0
    factor: 1.4
  stiffness_variation:
    rms_fraction: 0.08
    segment_m: 15.0
  extent_m: null
speed:
  start_milepost_m: 37642.0
  end_milepost_m: 40038.0
  start_speed_kmh: 0.0
  end_speed_kmh: 0.0
  dwell_start_s: 5.0
  dwell_end_s: 5.0
  lead_in_s: 20.0
  acceleration_m_per_s2: 1.0
  braking_m_per_s2: 1.0
  targets:
  - from_m: 37642.0
    speed_kmh: 50.0
  - from_m: 38040.0
    speed_kmh: 70.0
  - from_m: 38440.0
    speed_kmh: 40.0
  - from_m: 38690.0
    speed_kmh: 60.0
  - from_m: 38990.0
    speed_kmh: 50.0
  - from_m: 39300.0
    speed_kmh: 65.0
  - from_m: 39560.0
    speed_kmh: 55.0
  stops: []
vehicle:
  model: bogie
  wheelset_mass_kg: 260.0
  wheelset_roll_inertia_kg_m2: 65.0
  bogie_frame_mass_kg: 3450.0
  bogie_pitch_inertia_kg_m2: 1900.0
  bogie_roll_inertia_kg_m2: 1700.0
  car_body_mass_kg: 30000.0
  car_body_roll_inertia_kg_m2: 43000.0
  primary_stiffness_N_per_m: 450000.0
  primary_damping_N_s_per_m: 30000.0
  secondary_stiffness_N_per_m: 300000.0
  secondary_damping_N_s_per_m: 20000.0
  track_stiffness_N_per_m: 15690000.0
  track_damping_N_s_per_m: 40000.0
  track_mass_kg: 60.0
  rigid_track: false
  contact_stiffness_N_per_m: null
  wheel_radius_m: 0.34
  rail_radius_m: 0.3
  wheelbase_m: 1.8
  contact_half_spacing_m: 0.53
  primary_half_spacing_m: 0.75
  secondary_half_spacing_m: 0.9
  accelerometer_half_spacing_m: 0.75
run_yaml_vehicle:
  m1_kg: 130.0
  m2_kg: 8362.5
  k1_N_per_m: 15500000.0
  k2_N_per_m: 450000.0
  c2_N_s_per_m: 30000.0
  wheelbase_m: 1.8
simulation:
  rate_hz: 2000.0
accelerometers:
  sample_rate_hz: 100.0
  delay_s: 0.0
  units: m/s^2
  channels:
    az_a1_left:
      axle: 1
      rail: left
    az_a1_right:
      axle: 1
      rail: right
    az_a2_left:
      axle: 2
      rail: left
    az_a2_right:
      axle: 2
      rail: right
  sensor_highpass:
    corner_hz: 0.5
    order: 1
  ac_coupling:
    corner_hz: 0.1
    order: 1
  anti_alias:
    order: 6
    cutoff_hz: 40.0
  gain_error_rms: 0.01
  gains: {}
  noise_rms_g: 0.0005
  adc_bits: 24
  full_scale_g: 500.0
  decimals: 5
gps:
  rate_hz: 5.0
  noise_m: 1.5
  bias_m: 2.0
  bias_time_constant_s: 60.0
  altitude_noise_m: 3.0
  altitude_bias_m: 3.0
  latency_s: 0.1
  dropout_rate_per_s: 0.01
  dropout_mean_s: 1.0
  gaps:
  - from_m: 38905.0
    to_m: 38935.0
  antenna_offset_m: 0.0
  antenna_height_m: 3.6
  geoid_undulation_m: 49.5
  lat_lon_decimals: 7
  altitude_decimals: 2
trolley:
  enabled: true
  from_m: null
  to_m: null
  step_m: 0.5
  step_jitter_m: 0.05
  noise_mm: 0.3
  position_noise_m: 0.002
  write_milepost: true
  decimals_mm: 2
  position_decimals: 3
reference:
  milepost_m: 40038.0
  travel: increasing
truth:
  positions: true
  profile_step_m: 0.1
campaign: null
