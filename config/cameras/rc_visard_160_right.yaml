# The stereo camera's right view, as ROS camera_info: the left view's intrinsics, 0.16 m to
# its right (projection_matrix[3] = -f B = -1085 x 0.16).
image_width: 1280
image_height: 960
camera_name: stereo_right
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
  data: [1085.0, 0.0, 640.0, -173.6, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]
