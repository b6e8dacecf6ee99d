# The sessions are SIMULATED (sample_sessions/generate.sh): a short calibration (thesis
# protocol, 48 sub-volumes x 5 s, seed 41) and a one-minute validation (seed 42), the same
# motion and noise in the three studies errors-none, errors-coil and errors-mounting;
# here each receiver has its own 0.3 % coil gain/orthogonality errors (pipeline simulate
# --receiver-error 0.003, the same --sensor-seed in both sessions), which a position-only
# field cannot model (issue 14).
version: 1
name: errors-coil
description: >
  Simulated short calibration and validation, each receiver with 0.3 % coil gain and orthogonality errors (the same sensors in both sessions).
output: ../out/errors-coil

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
    file: ../sample_sessions/cal5_coil.log.zst
  - id: val
    role: validation
    file: ../sample_sessions/val5_coil.log.zst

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

variants:
  - name: plain
  - name: sensor-terms
    set: {fit.sensor_terms: true}
  - name: both
    set: {fit.sensor_terms: true, fit.refine_object: true}
