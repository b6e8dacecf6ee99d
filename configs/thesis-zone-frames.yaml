# Thesis tables 4.6-4.7: two polynomials (proximal 0-40 cm, distal 40-75 cm) from N
# randomly drawn frames per zone (a frame's zone is its centroid's), 3 draws per size; one
# polynomial from 100, 1,000 and 7,500 frames for comparison. SIMULATED sample sessions.
# The zones are fitted jointly: the thesis fitted each alone, which the simulated sweep
# does not allow (at most 22 of its frames lie wholly inside 40 cm).
# `pipeline run configs/thesis-zone-frames.yaml`; tables in out/thesis-zone-frames/study/.
version: 1
name: thesis-zone-frames
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-zone-frames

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
    records: false
  summarize:
    bin_mm: 100
    figures: false

sweeps:
  - name: two-polynomials
    set:
      partition.boundaries_mm: [400]
      filter.calibration.subsample.per_zone: true
    over:
      - {param: filter.calibration.subsample.frames, values: [50, 100, 500, 1000, 2000, 2608]}
    repeat: 3
  - name: one-polynomial
    over:
      - {param: filter.calibration.subsample.frames, values: [100, 1000, 7500]}
    repeat: 3

# The published figures, printed next to ours in out/thesis-zone-frames/study/study.md and .tex.
reference:
  source: "thesis tables 4.6-4.7"
  rows:
    two-polynomials_frames=50: {distance_mm: [6.8, 4.1], rotation_deg: [0.61, 0.77]}
    two-polynomials_frames=100: {distance_mm: [7.2, 5.5], rotation_deg: [0.6, 0.67]}
    two-polynomials_frames=500: {distance_mm: [6.3, 3.6], rotation_deg: [0.53, 0.56]}
    two-polynomials_frames=1000: {distance_mm: [6.1, 3.2], rotation_deg: [0.51, 0.55]}
    two-polynomials_frames=2000: {distance_mm: [6.1, 3.2], rotation_deg: [0.52, 0.58]}
    two-polynomials_frames=2608: {distance_mm: [6.1, 3.2], rotation_deg: [0.52, 0.56]}
    one-polynomial_frames=100: {distance_mm: [6.6, 2.9], rotation_deg: [0.53, 0.13]}
    one-polynomial_frames=1000: {distance_mm: [6.1, 3.0], rotation_deg: [0.49, 0.32]}
    one-polynomial_frames=7500: {distance_mm: [6.1, 2.96], rotation_deg: [0.49, 0.81]}
