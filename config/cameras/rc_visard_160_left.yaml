# The stereo camera's left view, as ROS camera_info (camera_calibration's YAML). An rc_visard
# 160-like pair: 1280 x 960 px, about 61 x 48 degrees, a 0.16 m baseline; rectified, so no
# distortion. The sim's camera images with it and the vision node triangulates with it; where
# the camera is on the robot is `[camera]` of config/moca.toml.
image_width: 1280
image_height: 960
camera_name: stereo_left
camera_matrix:
  rows: 3
  cols: 3
  data: [1085.0, 0.0, 640.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]
