# Thesis annex V (tables 6.8-6.10): the validation statistics with the validation frames
# filtered at 10, 13, 16 and 20 mm / degrees (mean over the frame's pairs), and within
# 75 to 140 cm of the transmitter. One model (the default fit); only the validation
# filters vary. SIMULATED sample sessions. `pipeline run configs/thesis-validation-filters.yaml`.
version: 1
name: thesis-validation-filters
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-validation-filters

tracker:
  format: fastrak_ascii
  stations: [1, 2, 3, 4]
  output_list: [2, 4, 1]      # factory default: position, Euler angles, CR LF
  units: in                   # factory default
  rate_hz: 120

# Regular tetrahedron, 200 mm edges, origin at its centroid; each sensor mounted in a
# different orientation so that the pair vectors and rotations are far from parallel.
object:
  name: tetrahedron-200
  stations:
    - station: 1
      position_mm: [70.710678, 70.710678, 70.710678]
      euler_deg: [0, 0, 0]
    - station: 2
      position_mm: [70.710678, -70.710678, -70.710678]
      euler_deg: [90, 0, 0]
    - station: 3
      position_mm: [-70.710678, 70.710678, -70.710678]
      euler_deg: [0, 0, 90]
    - station: 4
      position_mm: [-70.710678, -70.710678, 70.710678]
      euler_deg: [-120, 35, 45]

sessions:
  - id: cal
    role: calibration
    file: ../sample_sessions/cal.log.zst
  - glob: ../sample_sessions/val_[ab].log.zst
    role: validation
  # The same tracker with another output list and unit (the boardLab list, centimetres).
  - id: val_cm
    role: validation
    file: ../sample_sessions/val_cm.log.zst
    tracker:
      output_list: [0, 2, 0, 0, 11, 1]
      units: cm

stages:
  ingest:
    resplit_fused_lines: true
    max_defective_fraction: 0.5
  pairs:
    align: interpolate          # stations resampled to the frame's common time
  filter:
    # The thesis' ideal calibration volume: a 75 cm half-ball, 30 cm above the treadmill
    # belt (650 mm below the transmitter in this simulated scene).
    calibration:
      max_radius_mm: 750
      half_space: {normal: [0, 0, 1], offset_mm: 350}
    # The validation sessions' "filtered" statistics use the same volume; "all" uses every frame.
    validation: {}
  partition:
    boundaries_mm: []           # one zone
  fit:
    basis: legendre
    degree: 4
    method: difference
    robust: huber
  apply:
    # val_cm was recorded with another output list and in centimetres, on purpose: the
    # poses are the same quantities once ingested, so the model may be applied to it.
    allow_other_tracker_settings: true
    records: false
  summarize:
    bin_mm: 100
    figures: false

variants:
  - {name: thresholds-10, set: {filter.validation.max_distance_error_mm: 10, filter.validation.max_rotation_error_deg: 10}}
  - {name: thresholds-13, set: {filter.validation.max_distance_error_mm: 13, filter.validation.max_rotation_error_deg: 13}}
  - {name: thresholds-16, set: {filter.validation.max_distance_error_mm: 16, filter.validation.max_rotation_error_deg: 16}}
  - {name: thresholds-20, set: {filter.validation.max_distance_error_mm: 20, filter.validation.max_rotation_error_deg: 20}}
sweeps:
  - name: radius
    over:
      - {param: filter.validation.max_radius_mm, values: [750, 900, 1100, 1400]}

# The published figures, printed next to ours in out/thesis-validation-filters/study/study.md and .tex.
reference:
  source: "thesis annex V, one polynomial"
  rows:
    thresholds-10: {distance_mm: [4.6, 3.3], rotation_deg: [0.49, 0.46]}
    thresholds-13: {distance_mm: [6.5, 5.9], rotation_deg: [0.67, 0.74]}
    thresholds-16: {distance_mm: [9.8, 10.0], rotation_deg: [0.96, 1.0]}
    thresholds-20: {distance_mm: [17.2, 22.5], rotation_deg: [1.41, 1.51]}
