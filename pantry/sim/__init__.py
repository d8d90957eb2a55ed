"""pantry.sim: the robot loop in a physics simulator (PyBullet), in one package.

    pantry rollout world=sim perception=camera executor=arm    # camera -> perception -> policy -> arm

Layers, each importing only those above it (and pantry.world, pantry.expert, config, keys):

    bullet        pybullet with its banner muted (every physics module imports it from here)
    scene, stability   the bodies of a pantry Scene; the physical support rule
    camera        depth, segmentation and colour frames
    perception    poses and identities from the frames and the catalog
    belief        the planner's reading of the measurements (plan_view)
    panda, planner, arm   the rail-mounted Panda, motion planning on the belief, execution in physics
    goal          the settled simulator's verdict on an episode
    loop_log      the loop's topics in the rollout log (no pybullet)
    loop_metrics  what the loop adds to episodes.parquet, metrics.json, sim_timing.json (no pybullet)
    loop          SimWorld: the rollout's world in the simulator (reset, observe, execute, finish)

Where it sits: world -> expert -> sim -> rollout. It imports nothing from dataset, model,
train, evaluate, rollout or later; the rollout runner drives SimWorld, the rollout log and
outputs call loop_log and loop_metrics, and the replay reads loop_log's records. Importing
the package loads nothing (pybullet comes with the physics modules only).
"""
