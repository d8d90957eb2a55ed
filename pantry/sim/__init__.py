"""pantry.sim: the world in a physics simulator (PyBullet): scene, camera, perception, arm.

    perception=camera executor=arm   (pantry rollout) runs camera -> perception -> policy -> arm

Downstream of `world` and `expert`; the rollout runner calls it through
`pantry.rollout.sim_loop`, so nothing here knows about logging or policies.
"""
