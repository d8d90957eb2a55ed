# The same model choosing only among the moves the world allows now: a learned heuristic
# inside a symbolic check.
name: masked
