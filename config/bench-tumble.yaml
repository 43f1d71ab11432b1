# A hard release: the base yaws strongly (negative, about z). Past about -50 deg the left camera
# no longer sees the front face and the right camera no longer sees the right face: the left
# camera sees the left face, the right camera only the front face. No face is seen by both
# cameras (no stereo) and the right camera has none of its own marks (no non-stereo), but
# every camera still sees three marks, so the joint method keeps the base. The target is
# behind and to the right, reachable (yaw-joint limit) only once the base has turned.
# Check with tools/sim/scenario_coverage.py tumble.
extends: bench.yaml
name: bench-tumble

target:
  position: [-0.113, -0.065, 0.14]

twin:
  release:
    linear_momentum: [0.0, 0.0, 0.0]
    angular_momentum: [0.0, 0.0, -0.0012]    # N m s about the base's com: yaw to the right
