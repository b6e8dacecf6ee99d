# Thesis table 4.5: two polynomials, the proximal zone's radius from 25 to 65 cm, on the
# SIMULATED sample sessions. `joint` (ours) ties the zones by the pairs that straddle the
# boundary; `drop` is the thesis' fit (each zone alone, frames across the boundary
# dropped), possible here only from 45 to 55 cm: the simulated sweep has at most 22
# frames wholly inside 40 cm and 5 beyond 60 cm, too few for a degree-4 fit (the refusals
# are what `pipeline run --variant proximal-drop` would print for the other radii).
# `pipeline run configs/thesis-proximal-radius.yaml`; tables in out/thesis-proximal-radius/study/.
version: 1
name: thesis-proximal-radius
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-proximal-radius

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
    # A sweep of deliberately weak variants (tiny calibrations, cut volumes): their
    # validation errors are meant to exceed their calibration's. The calibration health
    # check (for nightly runs of one calibration) would flag them all and exit 5.
    health: {enabled: false}

variants:
  - name: one-polynomial
sweeps:
  - name: proximal-joint
    set: {partition.straddling: joint}
    over:
      - {param: partition.boundaries_mm, values: [[250], [300], [350], [400], [450], [500], [550], [600], [650]]}
  - name: proximal-drop
    set: {partition.straddling: drop}
    over:
      - {param: partition.boundaries_mm, values: [[450], [500], [550]]}

# The published figures, printed next to ours in out/thesis-proximal-radius/study/study.md and .tex.
reference:
  source: "thesis table 4.5 (zones fitted alone)"
  rows:
    one-polynomial: {distance_mm: [6.1, 3.0], rotation_deg: [0.49, 0.17]}
    proximal-joint_boundaries_mm=350: {distance_mm: [6.0, 2.9], rotation_deg: [0.48, 0.43]}
    proximal-joint_boundaries_mm=400: {distance_mm: [5.9, 2.9], rotation_deg: [0.47, 0.31]}
    proximal-joint_boundaries_mm=450: {distance_mm: [6.0, 3.0], rotation_deg: [0.48, 0.29]}
    proximal-joint_boundaries_mm=500: {distance_mm: [8.0, 8.2], rotation_deg: [0.61, 0.55]}
    proximal-joint_boundaries_mm=550: {distance_mm: [7.4, 7.8], rotation_deg: [0.62, 0.65]}
    proximal-joint_boundaries_mm=600: {distance_mm: [6.3, 3.1], rotation_deg: [0.57, 0.41]}
    proximal-joint_boundaries_mm=650: {distance_mm: [6.2, 3.1], rotation_deg: [0.53, 0.34]}
    proximal-drop_boundaries_mm=450: {distance_mm: [6.0, 3.0], rotation_deg: [0.48, 0.29]}
    proximal-drop_boundaries_mm=500: {distance_mm: [8.0, 8.2], rotation_deg: [0.61, 0.55]}
    proximal-drop_boundaries_mm=550: {distance_mm: [7.4, 7.8], rotation_deg: [0.62, 0.65]}
