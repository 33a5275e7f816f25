# A (k1, k3) gain map of subject A over the forward speed bump (repeat 1): 20 x 20 = 400 runs.
# python scripts/sweep.py config/sweeps/gain_map_A_forward_bump.yaml --out runs/gain_map_A.parquet
# python scripts/gain_map.py runs/gain_map_A.parquet --out runs/gain_map_A
subjects: [A]
conditions: [forward_bump]
repeats: [1]
grid:
  controller.k1: {from: 100, to: 1000, num: 20}     # [A/rad]
  controller.k3: {from: 2, to: 80, num: 20}         # [A·s/rad]
