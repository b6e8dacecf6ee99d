# Issue 3's results table: the default study's correction with and without station time
# alignment, by both fit methods, at degrees 2 to 6 (20 variants), on the SIMULATED
# sample sessions. `pipeline run configs/correction-table.yaml`; the table is
# out/correction-table/study/study.md (and variants.csv for every statistic).
version: 1
name: correction-table
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/correction-table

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
    validation:
      max_radius_mm: 750
      half_space: {normal: [0, 0, 1], offset_mm: 350}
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
  summarize:
    bin_mm: 100

sweeps:
  - name: table
    over:
      - {param: pairs.align, values: [interpolate, none]}
      - {param: fit.method, values: [difference, gradient]}
      - {param: fit.degree, values: [2, 3, 4, 5, 6]}
