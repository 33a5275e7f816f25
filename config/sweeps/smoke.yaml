# 20 runs: subjects A and G, forward bump, 10 seeded random gain pairs each (the tests' sweep).
subjects: [A, G]
conditions: [forward_bump]
repeats: [1]
duration: 6.0
sample:
  n: 10
  seed: 3
  params:
    controller.k1: {uniform: [150, 900]}
    controller.k3: {loguniform: [2, 80]}
