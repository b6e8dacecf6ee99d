# Thesis tables 4.1-4.2, configuration 2: the sensors 20 cm apart (the sample sessions'
# 200 mm tetrahedron). Configuration 1 (15 cm) is configs/thesis-spacing-15cm.yaml.
# Both as the thesis fitted them: no station alignment, least squares, no robust loss.
# `pipeline run configs/thesis-spacing-15cm.yaml` and `pipeline run configs/thesis-spacing-20cm.yaml`.
version: 1
name: thesis-spacing-20cm
description: >
  Thesis tables 4.1-4.2, sensors 20 cm apart: the sample sessions (200 mm tetrahedron).
output: ../out/thesis-spacing-20cm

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

stages:
  ingest:
    resplit_fused_lines: true
    max_defective_fraction: 0.5
  pairs:
    align: none                 # the thesis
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
    robust: none
  summarize:
    bin_mm: 100

# The published figures, printed next to ours in out/thesis-spacing-20cm/study/study.md and .tex.
reference:
  source: "thesis table 4.2"
  rows:
    default: {distance_mm: [6.1, 3.0], rotation_deg: [0.49, 0.31]}
