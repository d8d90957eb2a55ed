# The labelling planner itself (DESIGN.md section 3): the reference every policy is measured by.
name: expert
