# The paper's future work: park an object at the free pose nearest to where it stands.
intermediate: nearest_free
grid_step: 0.01
