image: map.pgm
resolution: 0.075000
origin: [-10.500000, -10.500000, 0.000000]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
