# Three cube sizes: a simpler catalog for tests and ablations (x, y, z in metres).
small_cube: [0.04, 0.04, 0.04]
medium_cube: [0.06, 0.06, 0.06]
large_cube: [0.09, 0.09, 0.09]
