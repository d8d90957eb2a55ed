# The paper's table for up to 10 objects; beyond, the work area grows by sqrt(n / 10) in width
# and depth (n = 100: 2.53 x 1.90 m), so that each object has the room it has at 10 and large
# scenes sample without dropped scenes. The staging strip keeps its 0.3 m depth.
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
grow_from: 10
