#!/usr/bin/env bash
# Regenerates the sample sessions. They are SIMULATED (pipeline simulate: a synthetic,
# physically motivated distortion field), not recordings of a real FASTRAK.
# The ground truth (*.truth.parquet) is written too but not committed (see README.md).
# Usage: sample_sessions/generate.sh [path/to/pipeline]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${1:-"cargo run --release --quiet --"}
sim() { $bin simulate --out "$here" --compress zst "$@"; }
sim --id cal   --protocol calibration --seed 1 --output-list 2,4,1 --units in
sim --id val_a --protocol validation  --seed 2 --seconds 60 --output-list 2,4,1 --units in
sim --id val_b --protocol validation  --seed 3 --seconds 60 --output-list 2,4,1 --units in
sim --id val_cm --protocol validation --seed 4 --seconds 60 --output-list 0,2,0,0,11,1 --units cm
# The thesis' 15 cm sensor spacing (tables 4.1-4.2): the same protocols with a 150 mm object.
sim --id cal150 --protocol calibration --seed 11 --output-list 2,4,1 --units in --edge-mm 150
sim --id val150 --protocol validation  --seed 12 --seconds 60 --output-list 2,4,1 --units in --edge-mm 150
# A calibration session with its optical recording (issue 5): markers on the object, 100 Hz,
# 0.1 mm noise, a lab frame and a clock offset (pipeline::simulate::optical).
sim --id cal_optical --protocol calibration --seed 31 --dwell 2 --transition 1 --output-list 2,4,1 --units in --optical csv --register-dwell 5
sim --id val_optical --protocol validation --seed 32 --seconds 60 --output-list 2,4,1 --units in --optical c3d --register-dwell 5
# Issue 14: the sensors' own errors and a mis-mounted object, against the same short
# protocol without them (48 sub-volumes x 5 s; configs/errors-{none,coil,mounting}.yaml).
sim --id cal5       --protocol calibration --seed 41 --dwell 5 --output-list 2,4,1 --units in
sim --id val5       --protocol validation  --seed 42 --seconds 60 --output-list 2,4,1 --units in
sim --id cal5_coil  --protocol calibration --seed 41 --dwell 5 --output-list 2,4,1 --units in --receiver-error 0.003
sim --id val5_coil  --protocol validation  --seed 42 --seconds 60 --output-list 2,4,1 --units in --receiver-error 0.003
sim --id cal5_mount --protocol calibration --seed 41 --dwell 5 --output-list 2,4,1 --units in --object-error 1,0.5
sim --id val5_mount --protocol validation  --seed 42 --seconds 60 --output-list 2,4,1 --units in --object-error 1,0.5
