# Thesis table 3.1 and figures 4.1-4.2: the number of calibration frames, 5 to 10,562, each
# size drawn at random 3 times (the thesis' protocol), on the SIMULATED sample sessions.
# `pipeline run configs/thesis-frames.yaml`; tables and figures in out/thesis-frames/study/.
#
# Two sweeps: `frames` is the thesis' fit (no ridge): below 23 frames a degree-4 fit is
# refused (METHOD.md 5.5), where the thesis' fits diverged; `frames-ridge` adds a
# degree-weighted ridge so that every size gives a usable correction.
version: 1
name: thesis-frames
description: >
  Simulated calibration sweep (thesis protocol, 48 sub-volumes x 15 s) and three
  validation sweeps of a 200 mm tetrahedral object near metal and a treadmill slab.
output: ../out/thesis-frames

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
    records: false              # the variants are compared by their pair errors
  summarize:
    bin_mm: 100
    figures: false              # 66 variants: the study's sweep figures are enough
    # A sweep of deliberately weak variants (tiny calibrations, cut volumes): their
    # validation errors are meant to exceed their calibration's. The calibration health
    # check (for nightly runs of one calibration) would flag them all and exit 5.
    health: {enabled: false}

sweeps:
  - name: frames
    over:
      - {param: filter.calibration.subsample.frames, values: [25, 37, 50, 100, 1000, 7500, 10000, 10562]}
    repeat: 3
  - name: frames-ridge
    set:
      fit.ridge: {position: 0.01, orientation: 1.0e-5, degree_weighted: true}
    over:
      - {param: filter.calibration.subsample.frames, values: [5, 6, 10, 25, 37, 50, 100, 1000, 7500, 10000, 10562]}
    repeat: 3

# The published figures, printed next to ours in out/thesis-frames/study/study.md and .tex.
reference:
  source: "thesis table 4.3"
  rows:
    frames_frames=100: {distance_mm: [6.6, 2.9], rotation_deg: [0.53, 0.13]}
    frames_frames=1000: {distance_mm: [6.1, 3.0], rotation_deg: [0.49, 0.17]}
    frames_frames=10562: {distance_mm: [6.1, 3.0], rotation_deg: [0.49, 0.17]}
