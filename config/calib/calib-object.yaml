# A stepped calibration object of 12 dots placed at the holder (rack frame, metres):
# three rows of four dots at z = +0.08, 0, -0.08 m; the middle row is recessed 14 cm and the
# outer columns stand 4 cm proud, so the points are not coplanar. Its `order` lists, for the
# example rack cameras (config/calib/rack-stereo.yaml), the dots in image reading order:
# rows top to bottom, each row left to right. Re-list it for another camera placement.
format: jamicbot-calib-object/1
world_frame: rack
dots: bright
points:
  P01: [0.14, 0.12, 0.08]
  P02: [0.1, 0.04, 0.08]
  P03: [0.1, -0.04, 0.08]
  P04: [0.14, -0.12, 0.08]
  P05: [0.0, 0.12, 0.0]
  P06: [-0.04, 0.04, 0.0]
  P07: [-0.04, -0.04, 0.0]
  P08: [0.0, -0.12, 0.0]
  P09: [0.14, 0.12, -0.08]
  P10: [0.1, 0.04, -0.08]
  P11: [0.1, -0.04, -0.08]
  P12: [0.14, -0.12, -0.08]
order:
  left: [P04, P03, P02, P01, P08, P07, P06, P05, P12, P11, P10, P09]
  right: [P04, P03, P02, P01, P08, P12, P07, P11, P06, P10, P05, P09]
