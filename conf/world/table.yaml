# The paper's table: a 0.8 x 0.6 m work area with a 0.3 m staging strip behind it.
defaults:
  - objects: ycb
width: 0.8
depth: 0.6
staging_depth: 0.3
min_gap: 0.01
gripper_clearance: 0.03
p_stack: 0.35
max_levels: 3
max_attempts: 1000
