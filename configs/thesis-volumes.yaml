# Thesis tables 4.8-4.11: calibration volume larger than (validation within 38 cm), smaller
# than (validation to 140 cm) and equal to (75 cm) the validation volume, each with one
# polynomial, two zones split at 40 cm ("homogeneous") and at 37.5 cm ("heterogeneous":
# the thesis drew 652 and 3,128 frames; here each zone keeps all its frames, whose density
# differs). The calibration volume is the thesis' (75 cm half-ball, 30 cm above the belt);
# the validation sessions' own extent limits the "140 cm" case (see configs/README.md).
# SIMULATED sample sessions. `pipeline run configs/thesis-volumes.yaml`.
version: 1
name: thesis-volumes
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-volumes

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
    # A sweep of deliberately weak variants (tiny calibrations, cut volumes): their
    # validation errors are meant to exceed their calibration's. The calibration health
    # check (for nightly runs of one calibration) would flag them all and exit 5.
    health: {enabled: false}

sweeps:
  - name: volumes
    over:
      - {param: filter.validation.max_radius_mm, values: [380, 1400, 750]}
      - {param: partition.boundaries_mm, values: [[], [400], [375]]}

# The published figures, printed next to ours in out/thesis-volumes/study/study.md and .tex.
reference:
  source: "thesis tables 4.9-4.11"
  rows:
    volumes_max_radius_mm=380_boundaries_mm=none: {distance_mm: [2.9, 1.9], rotation_deg: [0.4, 0.24]}
    volumes_max_radius_mm=380_boundaries_mm=400: {distance_mm: [2.5, 1.9], rotation_deg: [0.36, 0.23]}
    volumes_max_radius_mm=380_boundaries_mm=375: {distance_mm: [2.5, 1.8], rotation_deg: [0.35, 0.23]}
    volumes_max_radius_mm=1400_boundaries_mm=none: {distance_mm: [6.5, 5.9], rotation_deg: [0.67, 0.74]}
    volumes_max_radius_mm=1400_boundaries_mm=400: {distance_mm: [6.2, 5.5], rotation_deg: [0.51, 0.49]}
    volumes_max_radius_mm=1400_boundaries_mm=375: {distance_mm: [6.4, 5.6], rotation_deg: [0.49, 0.42]}
    volumes_max_radius_mm=750_boundaries_mm=none: {distance_mm: [10.9, 31.2], rotation_deg: [0.9, 1.74]}
    volumes_max_radius_mm=750_boundaries_mm=400: {distance_mm: [8.8, 23.8], rotation_deg: [0.89, 1.48]}
    volumes_max_radius_mm=750_boundaries_mm=375: {distance_mm: [8.5, 20.7], rotation_deg: [0.91, 1.53]}
