# Ground truth (issue 5): the object-only fit against the direct fit of the prior work
# (Ikits et al. 2001), on the two sample sessions with an optical recording. Both SIMULATED
# (pipeline simulate --optical, see sample_sessions/README.md): a Vicon-like recording of
# five markers on the object at 100 Hz, in a lab frame a rigid transform away from the
# transmitter's, on a clock 0.3712 s ahead.
#
#   pipeline run configs/optical-truth.yaml
#
# Per variant, out/optical-truth/variants/V/absolute.* has the absolute errors against
# the truth; out/optical-truth/study/study.md puts the two methods side by side.
version: 1
name: optical-truth
description: >
  Object-only (difference rows) and direct (against the optical truth) fits of the same
  simulated calibration sweep, compared on a validation sweep by their absolute errors.
output: ../out/optical-truth

tracker:
  format: fastrak_ascii
  stations: [1, 2, 3, 4]
  output_list: [2, 4, 1]
  units: in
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

# The markers on the object, in its frame (as the simulator places them:
# pipeline::simulate::optical::OpticalSpec::default_for).
optical:
  markers:
    - {label: "obj:m1", position_mm: [90.0, 0.0, 110.0]}
    - {label: "obj:m2", position_mm: [-60.0, 80.0, 105.0]}
    - {label: "obj:m3", position_mm: [-40.0, -95.0, 112.0]}
    - {label: "obj:m4", position_mm: [20.0, 30.0, 160.0]}
    - {label: "obj:m5", position_mm: [110.0, 70.0, 95.0]}
  max_residual_mm: 2
  max_lag_s: 2
  register_within_mm: 200     # the sensors of the registration dwell (5 s at 0.19 m)

sessions:
  - id: cal_optical
    role: calibration
    file: ../sample_sessions/cal_optical.log.zst
    optical: ../sample_sessions/cal_optical.optical.csv.zst
  - id: val_optical
    role: validation
    file: ../sample_sessions/val_optical.log.zst
    optical: ../sample_sessions/val_optical.optical.c3d.zst

stages:
  pairs:
    align: interpolate
  filter:
    calibration:
      max_radius_mm: 750
      half_space: {normal: [0, 0, 1], offset_mm: 350}
    validation:
      max_radius_mm: 750
      half_space: {normal: [0, 0, 1], offset_mm: 350}
  fit:
    basis: legendre
    degree: 4
  summarize:
    bin_mm: 100

variants:
  - name: object_only
  - name: direct
    set: {fit.method: direct}
