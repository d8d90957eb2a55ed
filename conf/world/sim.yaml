# The paper's table for the simulated arm (pantry rollout world=sim executor=arm): a deviation
# from world=table, stated in docs/sim.md. The Franka hand closes top-down with a finger on each
# side and a 20 cm wide palm and wrist above them: a neighbour within 3 cm (the paper's
# clearance) leaves no room for a finger, and one stack on another of three levels tips under
# physics far more often than two. Wider gaps and two levels keep the world's moves ones the
# arm can make.
defaults:
  - objects: ycb
width: 0.8
depth: 0.6
staging_depth: 0.3
min_gap: 0.04
gripper_clearance: 0.05
p_stack: 0.35
max_levels: 2
max_attempts: 1000
