# Thesis tables 4.1-4.2, configuration 1: the sensors 15 cm apart (a tetrahedron with
# 150 mm edges), calibration and validation sessions simulated with the thesis' protocol
# (sample_sessions/cal150, val150). Configuration 2 (20 cm) is configs/default.yaml.
# Both as the thesis fitted them: no station alignment, least squares, no robust loss.
# `pipeline run configs/thesis-spacing-15cm.yaml` and `pipeline run configs/thesis-spacing-20cm.yaml`.
version: 1
name: thesis-spacing-15cm
description: >
  Thesis tables 4.1-4.2, sensors 15 cm apart: simulated calibration sweep (thesis
  protocol) and validation sweep of a 150 mm tetrahedral object.
output: ../out/thesis-spacing-15cm

tracker:
  format: fastrak_ascii
  stations: [1, 2, 3, 4]
  output_list: [2, 4, 1]      # factory default: position, Euler angles, CR LF
  units: in                   # factory default
  rate_hz: 120

# Regular tetrahedron, 150 mm edges (the simulator's object: `pipeline simulate --print-object --edge-mm 150`).
object:
  name: tetrahedron-150
  stations:
    - station: 1
      position_mm: [53.033009, 53.033009, 53.033009]
      euler_deg: [0, 0, 0]
    - station: 2
      position_mm: [53.033009, -53.033009, -53.033009]
      euler_deg: [90, 0, 0]
    - station: 3
      position_mm: [-53.033009, 53.033009, -53.033009]
      euler_deg: [0, 0, 90]
    - station: 4
      position_mm: [-53.033009, -53.033009, 53.033009]
      euler_deg: [-120, 35, 45]

sessions:
  - id: cal150
    role: calibration
    file: ../sample_sessions/cal150.log.zst
  - id: val150
    role: validation
    file: ../sample_sessions/val150.log.zst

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

# The published figures, printed next to ours in out/thesis-spacing-15cm/study/study.md and .tex.
reference:
  source: "thesis table 4.2"
  rows:
    default: {distance_mm: [6.9, 5.3], rotation_deg: [1.04, 0.6]}
