# The embedded default line: a simulated recording modelled on the paper's
# stretch of Alicante tram line 1, mileposts 37+642 (Hospital Vila) to
# 40+038 (Hiper Finestrat), with a full trolley survey.
#
# Regenerate (the test tests/integration/test_simulate_cli.py proves that the
# shipped run/ and truth/ equal a fresh regeneration byte for byte):
#
#   trackcal simulate data/lines/alicante-l1/config.yaml --out data/lines/alicante-l1 --overwrite
#
# The alignment is synthetic (the real one is not public): a plausible mix of
# straights, clothoids and arcs of a metre-gauge interurban tram, placed so
# that milepost 40038 sits at the reference point of run-format.md
# (x 747864.7, y 4270939.0, EPSG:23030), heading north-east. Units are in the
# key names; every key is documented in trackcal/simulate/config.py.
name: alicante-l1-hospital-vila-hiper-finestrat-sim
seed: 20250611

line:
  crs: EPSG:23030
  start_milepost_m: 37550
  anchor: {milepost_m: 40038.0, x: 747864.7, y: 4270939.0, azimuth_deg: 48.0}
  elements:                                                          # ends at
    - {type: straight, length_m: 230}                                # 37780
    - {type: clothoid, length_m: 40, to_radius_m: 350, turn: right}  # 37820
    - {type: arc, length_m: 180, radius_m: 350, turn: right}         # 38000
    - {type: clothoid, length_m: 40}                                 # 38040
    - {type: straight, length_m: 420}                                # 38460
    - {type: clothoid, length_m: 30, to_radius_m: 160, turn: left}   # 38490
    - {type: arc, length_m: 150, radius_m: 160, turn: left}          # 38640
    - {type: clothoid, length_m: 30}                                 # 38670
    - {type: straight, length_m: 300}                                # 38970
    - {type: clothoid, length_m: 35, to_radius_m: 250, turn: right}  # 39005
    - {type: arc, length_m: 260, radius_m: 250, turn: right}         # 39265
    - {type: clothoid, length_m: 35}                                 # 39300
    - {type: straight, length_m: 250}                                # 39550
    - {type: clothoid, length_m: 30, to_radius_m: 400, turn: left}   # 39580
    - {type: arc, length_m: 200, radius_m: 400, turn: left}          # 39780
    - {type: clothoid, length_m: 30}                                 # 39810
    - {type: straight, length_m: 290}                                # 40100
  heights:              # design rail level above the geoid, for GPS altitude
    - {milepost_m: 37550, height_m: 62.0}
    - {milepost_m: 38200, height_m: 71.5}
    - {milepost_m: 38900, height_m: 58.0}
    - {milepost_m: 39500, height_m: 66.0}
    - {milepost_m: 40100, height_m: 79.0}

irregularity:
  spectrum: german_low     # one-sided, m^2/(rad/m): 0.98 mm rms in D1, 3.3 mm over 1-200 m
  shortest_m: 1.0
  longest_m: 200.0
  coherence: 0.8
  grid_step_m: 0.05
  roughness: {rms_mm: 0.02, shortest_m: 0.1, longest_m: 1.0, exponent: -3.0}

# depth_mm positive down. Five beyond the N.R.V. 7-3-5.5 limits (difference
# 25 mm, variation 8 mm over 3 m), five within them; truth/defects.csv states
# what the whole true profile shows around each.
defects:
  - {kind: cosine_dip, milepost_m: 37880, length_m: 8, depth_mm: 5, rail: left, label: small-dip-37880}
  - {kind: cosine_dip, milepost_m: 38105, length_m: 12, depth_mm: 36, rail: left, label: deep-dip-38105}
  - {kind: dipped_joint, milepost_m: 38300, length_m: 1.5, depth_mm: 4, rail: both, label: joint-38300}
  - {kind: dipped_joint, milepost_m: 38520, length_m: 2.0, depth_mm: 11, rail: right, label: bad-joint-38520}
  - {kind: cosine_dip, milepost_m: 38800, length_m: 20, depth_mm: 10, rail: right, label: long-dip-38800}
  - {kind: cosine_dip, milepost_m: 39010, length_m: 4, depth_mm: 12, rail: both, label: short-dip-39010}
  - {kind: step, milepost_m: 39240, depth_mm: 4, ramp_m: 0.3, runout_m: 8, rail: right, label: small-step-39240}
  - {kind: step, milepost_m: 39420, depth_mm: 11, ramp_m: 0.3, runout_m: 15, rail: left, label: step-39420}
  - {kind: dipped_joint, milepost_m: 39620, length_m: 1.2, depth_mm: 5, rail: left, label: joint-39620}
  - {kind: cosine_dip, milepost_m: 39780, length_m: 50, depth_mm: 29, rail: right, label: long-sag-39780}

track:
  stiffness_sections:
    - {from_m: 38460, to_m: 38670, factor: 1.4}   # stiffer slab track in the tight curve
  stiffness_variation: {rms_fraction: 0.08, segment_m: 15.0}  # support varying from one stretch to the next

speed:
  start_milepost_m: 37642     # leading axle at the platform of Hospital Vila
  end_milepost_m: 40038       # stops at Hiper Finestrat, the reference point
  dwell_start_s: 5
  dwell_end_s: 5
  acceleration_m_per_s2: 1.0
  braking_m_per_s2: 1.0
  targets:
    - {from_m: 37642, speed_kmh: 50}
    - {from_m: 38040, speed_kmh: 70}   # long straight
    - {from_m: 38440, speed_kmh: 40}   # R 160 m curve
    - {from_m: 38690, speed_kmh: 60}
    - {from_m: 38990, speed_kmh: 50}   # R 250 m curve
    - {from_m: 39300, speed_kmh: 65}
    - {from_m: 39560, speed_kmh: 55}

vehicle:
  model: bogie                 # the richer bogie (see model/bogie.py); defaults: Table 3 class tram
run_yaml_vehicle:              # what the operator would state: the paper's Table 3
  m1_kg: 130
  m2_kg: 8362.5
  k1_N_per_m: 1.55e7
  k2_N_per_m: 4.5e5
  c2_N_s_per_m: 30000
  wheelbase_m: 1.8

simulation: {rate_hz: 2000}

accelerometers:
  sample_rate_hz: 100
  units: m/s^2
  sensor_highpass: {corner_hz: 0.5, order: 1}   # PCB 354C02: 0.5 Hz class
  ac_coupling: {corner_hz: 0.1, order: 1}
  anti_alias: {order: 6, cutoff_hz: 40}
  gain_error_rms: 0.01
  noise_rms_g: 0.0005
  adc_bits: 24
  full_scale_g: 500
  decimals: 5

gps:                        # Garmin 18x-5 Hz class
  rate_hz: 5
  noise_m: 1.5
  bias_m: 2.0
  bias_time_constant_s: 60
  altitude_noise_m: 3.0
  altitude_bias_m: 3.0
  latency_s: 0.1
  dropout_rate_per_s: 0.01
  dropout_mean_s: 1.0
  gaps:
    - {from_m: 38905, to_m: 38935}   # under a road bridge
  antenna_offset_m: 0.0
  antenna_height_m: 3.6
  geoid_undulation_m: 49.5

trolley:
  step_m: 0.5
  step_jitter_m: 0.05
  noise_mm: 0.3
  position_noise_m: 0.002
  write_milepost: true

reference: {milepost_m: 40038.0, travel: increasing}

truth:
  positions: true
  profile_step_m: 0.1
