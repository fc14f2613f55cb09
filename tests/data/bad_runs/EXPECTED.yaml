# The one error each broken run folder must raise (trackcal.errors.InputError).
#
# Each folder is a copy of valid_base/ (made by ../make_test_runs.py) with ONE
# defect. For each: the file the error must name, the column (a CSV column
# or a run.yaml key path; null: none), the 1-based data row (header = row 0;
# null: none), and text the message must contain. These answers were written
# from the defect, not copied from the reader's output.

missing_run_yaml:
  defect: run.yaml deleted
  file: run.yaml
  column: null
  row: null
  contains: [run.yaml, missing]
missing_accel_csv:
  defect: accel.csv deleted
  file: accel.csv
  column: null
  row: null
  contains: [accel.csv, missing]
missing_gps_csv:
  defect: gps.csv deleted
  file: gps.csv
  column: null
  row: null
  contains: [gps.csv, missing]
accel_missing_column_t:
  defect: column t removed from accel.csv
  file: accel.csv
  column: t
  row: null
  contains: ["'t'", missing, "columns present: az_a1_left"]
accel_misnamed_channel_column:
  defect: header az_a1_left spelt az_a1_lft
  file: accel.csv
  column: az_a1_left
  row: null
  contains: [run.yaml accelerometers.channels, "did you mean 'az_a1_lft'"]
accel_channel_absent:
  defect: column az_a2_right (named in run.yaml) removed from accel.csv
  file: accel.csv
  column: az_a2_right
  row: null
  contains: [missing from accel.csv, run.yaml accelerometers.channels, "columns present: t, az_a1_left"]
accel_nan:
  defect: az_a1_right is 'nan' at data row 37
  file: accel.csv
  column: az_a1_right
  row: 37
  contains: [NaN]
accel_non_numeric_cell:
  defect: az_a2_left is '0.1O3' (letter O) at data row 12
  file: accel.csv
  column: az_a2_left
  row: 12
  contains: [not a number, "'0.1O3'"]
accel_empty_cell:
  defect: az_a1_left empty at data row 25
  file: accel.csv
  column: az_a1_left
  row: 25
  contains: [empty]
accel_t_not_increasing:
  defect: t at data row 50 repeats the value of row 49
  file: accel.csv
  column: t
  row: 50
  contains: [does not increase]
accel_t_not_uniform:
  defect: t at data row 60 moved by +5 ms (step of 15 ms from row 59)
  file: accel.csv
  column: t
  row: 60
  contains: [not uniform, "0.015"]
accel_t_drifts:
  defect: run.yaml says 100.8 Hz for a 100 Hz file; every step is 0.8 % long
    (within the 1 % step tolerance) but by sample 63 (data row 64) t is
    63 * (0.01 - 1/100.8) = 5.0 ms, more than half a sample, off the grid
  file: accel.csv
  column: t
  row: 64
  contains: [drifts, sample_rate_hz]
accel_too_many_fields:
  defect: data row 70 has a sixth field
  file: accel.csv
  column: null
  row: 70
  contains: [6 fields, header has 5]
gps_inf:
  defect: lon is 'inf' at data row 3
  file: gps.csv
  column: lon
  row: 3
  contains: [infinite]
gps_empty:
  defect: gps.csv holds its header only
  file: gps.csv
  column: null
  row: null
  contains: [no fixes]
gps_single_fix:
  defect: gps.csv holds one fix
  file: gps.csv
  column: null
  row: 1
  contains: [only 1 fix]
gps_t_not_increasing:
  defect: t at data row 4 repeats row 3
  file: gps.csv
  column: t
  row: 4
  contains: [does not increase]
gps_lat_out_of_range:
  defect: lat = 138.52 at data row 2
  file: gps.csv
  column: lat
  row: 2
  contains: [outside, "-90, 90"]
gps_missing_alt:
  defect: column alt removed from gps.csv
  file: gps.csv
  column: alt
  row: null
  contains: [missing from gps.csv]
unit_mg:
  defect: accelerometers.units is mg
  file: run.yaml
  column: accelerometers.units
  row: null
  contains: ["'mg'", "'m/s^2' or 'g'"]
crs_unknown_epsg_99999:
  defect: survey.crs EPSG:99999 does not exist
  file: run.yaml
  column: survey.crs
  row: null
  contains: [EPSG:99999]
crs_geographic_epsg_4326:
  defect: survey.crs EPSG:4326 is geographic (degrees), not projected
  file: run.yaml
  column: survey.crs
  row: null
  contains: [geographic, projected in metres]
yaml_unknown_key_typo:
  defect: accelerometers.sample_rate_hz spelt sample_rate_hx
  file: run.yaml
  column: accelerometers.sample_rate_hx
  row: null
  contains: ["did you mean 'sample_rate_hz'"]
yaml_format_run2:
  defect: "format: run/2"
  file: run.yaml
  column: format
  row: null
  contains: [run/2, run/1]
yaml_bad_rail:
  defect: rail 'centre' for az_a1_left
  file: run.yaml
  column: accelerometers.channels.az_a1_left.rail
  row: null
  contains: ["'left' or 'right'", centre]
yaml_axle_zero:
  defect: axle 0 for az_a2_right
  file: run.yaml
  column: accelerometers.channels.az_a2_right.axle
  row: null
  contains: [">= 1"]
yaml_duplicate_key:
  defect: accelerometers.units given twice (line 10)
  file: run.yaml
  column: units
  row: null
  contains: [twice, line 10]
yaml_sample_rate_negative:
  defect: "sample_rate_hz: -100"
  file: run.yaml
  column: accelerometers.sample_rate_hz
  row: null
  contains: ["> 0"]
yaml_reference_missing_y:
  defect: reference.y left out
  file: run.yaml
  column: reference.y
  row: null
  contains: [required, reference.y]
yaml_vehicle_typo:
  defect: vehicle.m1_kg spelt m1_kgs
  file: run.yaml
  column: vehicle.m1_kgs
  row: null
  contains: ["did you mean 'm1_kg'"]
trolley_missing_z_right:
  defect: column z_right_mm removed from trolley.csv
  file: trolley.csv
  column: z_right_mm
  row: null
  contains: [missing from trolley.csv]
trolley_milepost_decreasing:
  defect: milepost_m values reversed, so they fall along the rows
  file: trolley.csv
  column: milepost_m
  row: null
  contains: [decreases, reverse]
trolley_nan:
  defect: z_left_mm is 'NaN' at data row 3
  file: trolley.csv
  column: z_left_mm
  row: 3
  contains: [NaN]
