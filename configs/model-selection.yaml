# Model selection (issue 4): the default study with its degree and ridge chosen by
# cross-validation on the calibration session. SIMULATED sample sessions.
# `pipeline run configs/model-selection.yaml`; see out/model-selection/variants/default/model.json.
version: 1
name: model-selection
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/model-selection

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
    # degree and ridge chosen by 5-fold cross-validation over contiguous blocks of the
    # calibration frames; the scores and the choice are in the model file (fit.selection)
    select:
      degrees: [2, 3, 4, 5, 6]
      ridge: [none, {position: 0.01, orientation: 1.0e-5, degree_weighted: true}]
      folds: 5
  apply:
    # val_cm was recorded with another output list and in centimetres, on purpose: the
    # poses are the same quantities once ingested, so the model may be applied to it.
    allow_other_tracker_settings: true
  summarize:
    bin_mm: 100
