# A trained run as the paper's iterative planner: the most probable target or intermediate
# move, whatever the world says; an illegal one ends the episode as a failure.
name: model
