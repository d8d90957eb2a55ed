# The verified rule's three best moves, each judged by playing the episode on in the world
# with the verified rule (pantry/rollout/lookahead.py): the move whose continuation solves the
# scene in the fewest moves. Never longer than the verified rule's own plan.
name: lookahead
