# The paper's expert: intermediate poses on a fixed strip at the far end of the table.
intermediate: staging
grid_step: 0.01
