# Office floor for path-toolkit, drawn (not scanned) by bench/make_office_map.py --seed 13:
# a 20 x 12 m building, corridor in the middle, 4 + 3 rooms with doors, rectangular
# furniture, a 0.5 m unknown margin. map_saver pixel values: 254 free, 0 occupied, 205 unknown.
image: office.pgm
resolution: 0.05
origin: [-0.5, -0.5, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
