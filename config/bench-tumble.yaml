# A harder release than the paper's: the robot is held pitched nose-down and yawed to the right,
# and the release sets it tumbling further both ways. Within a few frames the front face (the
# only one both cameras see) has left the left camera's view and the bottom face (the right
# camera's own) has turned away from the right camera: the left camera sees the left face, the
# right camera only the front face. Stereo and non-stereo lose the base; the joint method, which
# uses every mark in every camera, holds it and the arm captures the target.
extends: bench.yaml
name: bench-tumble

base:
  held_pose: {xyz: [0.0, 0.0, 0.0], rotation: {rpy: [0.0, 0.17, -0.3]}}

twin:
  release:
    linear_momentum: [0.0, 0.0, 0.0]
    angular_momentum: [0.0, 0.0012, -0.0007]    # N m s about the base's com
