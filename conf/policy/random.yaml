# A uniformly random legal move (seeded): the floor every learned policy must clear.
name: random
