# Thesis annex VI: outliers in the calibration sweep. The fit with every frame and a plain
# least-squares loss (the thesis' diverging case), then the thesis' filters (10 mm / 10
# degrees on the frame's mean pair error, also 5/5 and 20/20; mean + k SD), the volume
# filter, and a Huber loss without any filter. SIMULATED sample sessions (their
# calibration sweep crosses the region near the treadmill slab, where errors explode).
# `pipeline run configs/thesis-outliers.yaml`; the calibration frames coloured by error
# (annex VI figures 7-10) are in out/thesis-outliers/variants/*/figures/.
version: 1
name: thesis-outliers
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-outliers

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
    calibration: {}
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
    robust: none
  apply:
    # val_cm was recorded with another output list and in centimetres, on purpose: the
    # poses are the same quantities once ingested, so the model may be applied to it.
    allow_other_tracker_settings: true
    records: false
  summarize:
    bin_mm: 100

variants:
  - name: all-frames
  - name: thesis-10-10
    set: {filter.calibration.max_distance_error_mm: 10, filter.calibration.max_rotation_error_deg: 10}
  - name: thesis-5-5
    set: {filter.calibration.max_distance_error_mm: 5, filter.calibration.max_rotation_error_deg: 5}
  - name: thesis-20-20
    set: {filter.calibration.max_distance_error_mm: 20, filter.calibration.max_rotation_error_deg: 20}
  - name: mean-plus-1sd
    set: {filter.calibration.sd_k: 1}
  - name: mean-plus-2sd
    set: {filter.calibration.sd_k: 2}
  - name: volume
    set: {filter.calibration: {max_radius_mm: 750, half_space: {normal: [0, 0, 1], offset_mm: 350}}}
  - name: huber-no-filter
    set: {fit.robust: huber}

# The published figures, printed next to ours in out/thesis-outliers/study/study.md and .tex.
reference:
  source: "thesis annex VI table 9"
  rows:
    all-frames: {distance_mm: [6.3, 3.4], rotation_deg: [1.47, 0.84]}
    volume: {distance_mm: [4.9, 2.6], rotation_deg: [0.43, 0.24]}
    thesis-10-10: {distance_mm: [4.1, 2.5], rotation_deg: [0.32, 0.23]}
    thesis-5-5: {distance_mm: [4.9, 3.2], rotation_deg: [0.4, 0.32]}
