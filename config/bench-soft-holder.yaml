# The paper's aluminium-holder case: the holder's stored elastic energy pushes the robot at
# release, so the base drifts upward and pitches nose-down (about its y axis). The front face,
# the only one both cameras see, turns away from both before the arm gets to the target,
# while the side faces keep facing their own cameras: the stereo method loses the base,
# the non-stereo and joint methods keep it. The target sits higher so the arm reaches it only
# once the base has drifted up. Check with tools/sim/scenario_coverage.py soft-holder.
extends: bench.yaml
name: bench-soft-holder

target:
  position: [0.15, 0.0, 0.20]

twin:
  release:
    linear_momentum: [0.0, 0.0, 0.03]        # N s: about 4 cm/s upward
    angular_momentum: [0.0, 0.0024, 0.0]     # N m s about the base's com: nose-down pitch
