# The paper's aluminium-holder case: the soft holder gives the robot a push as it lets go, so the
# base drifts upward and turns (yaw to the right, roll to the left). The front face, the only
# one both cameras see, turns out of the left camera's view before the arm reaches the target,
# while the left face stays in the left camera's view and the bottom face in the right one's:
# the stereo method loses the base, the non-stereo and joint methods keep it.
extends: bench.yaml
name: bench-soft-holder

base:
  held_pose: {xyz: [0.0, 0.0, 0.0], rotation: {rpy: [0.17, 0.0, -0.26]}}

twin:
  release:
    linear_momentum: [0.0, 0.0, 0.01]           # N s: about 1.3 cm/s upward
    angular_momentum: [0.0005, 0.0, -0.0010]    # N m s about the base's com
