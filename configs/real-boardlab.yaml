# Real FASTRAK ASCII captures from zdeschaux/boardLab (three versions of one rawlog.raw):
# list 0,2,0,0,11,1 in centimetres, CR LF. The files carry no licence: they are read from
# ../shared/real_data/ (next to this repository), never copied into it.
# They are single-sensor recordings without a calibration object: measurement sessions.
version: 1
name: real-boardlab
output: ../out/real-boardlab
tracker:
  format: fastrak_ascii
  stations: [1]
  output_list: [0, 2, 0, 0, 11, 1]
  units: cm
sessions:
  - id: boardlab-11afdca      # 18,467 records and a truncated last line
    role: measurement
    file: ../../shared/real_data/boardLab/11afdca/rawlog.raw
  - id: boardlab-5f74ecc      # 11,789 records and 7 defective lines
    role: measurement
    file: ../../shared/real_data/boardLab/5f74ecc/rawlog.raw
  - id: boardlab-7165964      # 156 records of station 2
    role: measurement
    file: ../../shared/real_data/boardLab/7165964/rawlog.raw
    tracker:
      stations: [2]
