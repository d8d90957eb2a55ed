# The physics world of `pantry rollout perception=camera executor=arm` (pantry.config.SimConfig).
# Override any key, e.g. sim.camera.depth_noise=0.01 sim.camera.dropout=0.05 sim.settle_steps=240
gravity: 9.81
time_step: 0.0020833333333333333  # 1/480 s
solver_iterations: 20
friction: 0.6
spinning_friction: 0.001
restitution: 0.0
density: 400.0
settle_steps: 240
rail_y: 0.45
mount_height: 1.1
finger_stroke: 0.065  # per finger (pantry.config.SimConfig: the pudding box across its 110 mm side)
finger_extension: 0.3  # a hardware choice: slim rods between hand and fingers (docs/sim.md)
grasp_depth: 0.02
clearance: 0.04
approach: 0.08
speed: 1.0  # m/s, the hand's top speed on the way
carry_speed: 0.5  # m/s, holding a box
acceleration: 5.0  # m/s^2
carry_acceleration: 2.0  # m/s^2
joint_speed: 2.0  # rad/s
waypoint_spacing: 0.01
place_tol: 0.01
disturb_tol: 0.005
tilt_tol: 0.1
goal_tol: 0.01  # the episode's verdict: each settled body this close to its goal pose (metres),
goal_tilt_tol: 0.1  # this upright (radians)
goal_yaw_tol: 0.1  # and turned this little from the goal's yaw (radians): pantry.sim.goal
accept_tol: 0.005  # the planner reads a measured pose this close to its goal as at it (pantry.sim.belief)
stack_inset: 0.005  # simulated rollouts only: sampled stacks keep the top box this far inside its carrier
stack_within: true  # simulated rollouts only: a sampled stack's top box has its whole footprint on its carrier
retries: 3  # failed moves an episode may retry (re-perceive, replan) before it ends as move_failed
time_budget: 60.0  # simulated seconds per object before an episode ends as time_budget
camera:
  width: 320
  height: 240
  fov_y: 35.0
  near: 0.1
  far: 3.0
  eye: [0.4, -0.55, 1.25]
  target: [0.4, 0.45, 0.0]
  second_view: true  # look again from the mirrored pose behind the table for what the first view missed
  depth_noise: 0.0
  dropout: 0.0
