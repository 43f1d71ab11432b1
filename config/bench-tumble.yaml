# A hard case: the robot is held already yawed to the right (-34 deg) and the release gives it a
# further yaw to the right (about z). Past about -47 deg (within 0.2 s) the left camera no
# longer sees the front face, and from the start the right camera does not see the right face:
# the left camera sees the left face, the right camera only the front face. No face is seen by
# both cameras (no stereo) and the right camera has none of its own marks (no non-stereo),
# but three marks stay in view of each camera until the yaw passes about -100 deg (about 3 s
# after release), so the joint method keeps the base and the arm captures.
# Check with tools/sim/scenario_coverage.py tumble.
extends: bench.yaml
name: bench-tumble

target:
  position: [0.12, 0.0, 0.16]

twin:
  holder: {xyz: [0.0, 0.0, 0.0], rotation: {rpy: [0.0, 0.0, -0.6]}}
  release:
    linear_momentum: [0.0, 0.0, 0.0]
    angular_momentum: [0.0, 0.0, -0.0006]    # N m s about the base's com: yaw to the right
