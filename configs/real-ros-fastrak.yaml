# Real FASTRAK poses exported by ROS (`rostopic echo -p`) from
# jorgediosdado/polhemus_fastrak_driver: nanosecond epoch time, position in inches,
# quaternion stored x, y, z, w. The files carry no licence: they are read from
# ../shared/real_data/, never copied into this repository.
version: 1
name: real-ros-fastrak
output: ../out/real-ros-fastrak
tracker:
  format: table
  stations: [1]
  table:
    delimiter: comma
    header_line: 1
    time: {column: "%time", unit: ns}
    groups:
      - station: 1
        position:
          - field.transforms0.transform.translation.x
          - field.transforms0.transform.translation.y
          - field.transforms0.transform.translation.z
        position_unit: in
        quaternion_wxyz:
          - field.transforms0.transform.rotation.w
          - field.transforms0.transform.rotation.x
          - field.transforms0.transform.rotation.y
          - field.transforms0.transform.rotation.z
sessions:
  - id: ros-first        # a trial near metal
    role: measurement
    file: ../../shared/real_data/polhemus_fastrak_driver/Documents/experiment/first/f_Polh_tf.txt
  - id: ros-fourth
    role: measurement
    file: ../../shared/real_data/polhemus_fastrak_driver/Documents/experiment/fourth/fo_Polh_tf.txt
