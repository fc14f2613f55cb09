generator: trackcal 0.1.0 simulate
name: alicante-l1-hospital-vila-hiper-finestrat-sim
seed: 20250611
run_seed: 20250611
travel: increasing
started_utc: null
timing:
  gps_latency_s: 0.1
  acquisition_delay_s: 0.0
  anti_alias_group_delay_s: 0.015376705
  delay_s: 0.084623295
recording:
  start_milepost_m: 37642.0
  end_milepost_m: 40038.0
  duration_s: 186.74925
  samples: 18675
  max_speed_kmh: 70.0
  mean_moving_speed_kmh: 48.952
track:
  grid_step_m: 0.05
  grid_first_m: 37635.15
  grid_last_m: 40043.0
  spectrum: german_low
  expected_std_mm_per_band:
    D1: 0.9843
    D2: 1.651
    D3: 2.122
  profile_over_recording:
    left:
      std_mm: 3.44
      max_abs_mm: 30.05
    right:
      std_mm: 4.206
      max_abs_mm: 30.69
  defects: 10
  defects_exceeding_nrv: 5
  nrv_limits_mm:
    difference: 25.0
    variation_3m: 8.0
  distinct_track_stiffness_systems: 325
vehicle:
  model: bogie
  contact_stiffness_N_per_m: 1285590000.0
  static_wheel_load_N: 83283.0
  undamped_frequencies_hz:
  - 0.4347
  - 0.6118
  - 4.169
  - 4.346
  - 4.646
  - 46.27
  - 46.27
  - 48.79
  - 48.8
  - 893.2
  - 893.2
  - 910.3
  - 910.3
  equivalent_quarter_bogie:
    m1_kg: 130.0
    m2_kg: 8362.5
    k1_N_per_m: 15500819.0
    k2_N_per_m: 450000.0
    c2_N_s_per_m: 30000.0
    wheelbase_m: 1.8
accelerometers:
  channel_gains:
    az_a1_left: 1.0051273
    az_a1_right: 0.99974892
    az_a2_left: 1.0130554
    az_a2_right: 1.0016861
  analog_poles_hz:
  - 0.5
  - 0.1
  - 40.0
  - 40.0
  - 40.0
  - 40.0
  - 40.0
  - 40.0
  quantisation_step_m_per_s2: 0.000584522
  noise_rms_m_per_s2: 0.00490333
gps:
  fixes_written: 923
  fixes_dropped: 10
  horizontal_error_rms_m: 2.9721
  transformation: 'EPSG:23030 -> EPSG:4326: Inverse of UTM zone 30N + ED50 to WGS 84 (41) + axis order
    change (2D) (stated accuracy 1 m, grid es_ign_SPED2ETV2.tif); pipeline: proj=pipeline step inv proj=utm
    zone=30 ellps=intl step proj=hgridshift grids=es_ign_SPED2ETV2.tif step proj=unitconvert xy_in=rad
    xy_out=deg'
  bias_along_rms_m: 1.4275
trolley:
  points: 4792
  first_m: 37642.0
  last_m: 40037.965
