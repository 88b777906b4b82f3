# Worked example of a design study: `flexride sweep config/sweep.yaml --out sweep.parquet --plot sweep.png`
# Damper and spring rates of the paper's flexible vehicle, with 40 kg wheels and 200 kN/m tyres,
# on an ISO 8608 class C road at two speeds: 32 Latin-hypercube designs x 2 speeds = 64 cases,
# spectral method (stationary random response from H(jw) and the road PSD).
description: comfort vs suspension travel of the paper vehicle on a class C road
base: paper                      # a preset (paper, paper_rigid, rig) or a params file next to this spec
fixed:                           # set in every case (any solver key)
  wheels.front.mass: 40.0              # kg
  wheels.front.tyre_stiffness: 200000  # N/m
  wheels.rear.mass: 40.0
  wheels.rear.tyre_stiffness: 200000
method: spectral                 # spectral | time
design: lhs                      # grid | lhs (Latin hypercube, scipy.stats.qmc)
samples: 32
seed: 7
parameters:                      # vehicle.*, suspension.*, wheels.*, model.* keys
  suspension.front.damping: {min: 800, max: 6000, log: true}     # N s/m
  suspension.rear.damping: {min: 800, max: 6000, log: true}      # N s/m
  suspension.front.stiffness: {min: 20000, max: 50000}           # N/m
  suspension.rear.stiffness: {min: 20000, max: 50000}            # N/m
road:
  classes: [C]                   # ISO 8608 classes A-H
  speeds_mps: [15, 25]           # m/s
  # method time only: seeds: [1, 2, 3] and length_m: 500 (one seeded road per seed)
# time: {rate_hz: 1000, discard_s: 2}   # method time only
metrics: [a_w, susp_travel_rms, tyre_load_rms, deflection_mid_rms, accel_cg_rms]
plot: {kind: pareto}             # or {kind: heatmap, x: KEY, y: KEY, metric: NAME}
