# Box approximations of the YCB objects the paper's simulation uses (x, y, z in metres).
003_cracker_box: [0.060, 0.158, 0.210]
004_sugar_box: [0.038, 0.089, 0.175]
005_tomato_soup_can: [0.066, 0.066, 0.101]
006_mustard_bottle: [0.058, 0.095, 0.190]
007_tuna_fish_can: [0.085, 0.085, 0.033]
008_pudding_box: [0.035, 0.110, 0.089]
009_gelatin_box: [0.028, 0.085, 0.114]
010_potted_meat_can: [0.050, 0.097, 0.082]
