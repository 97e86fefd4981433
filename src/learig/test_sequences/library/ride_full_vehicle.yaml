name: ride_full_vehicle
description: Full vehicle on the class-B road at 22 m/s, passive then active; at least 25 % less body acceleration (paper 5.3, 32 %)
rig:
  model: full_vehicle
  speed: 22.0
  road: {class: B, length: 1200, seed: 1}
steps:
  - mode: passive
  - settle: 2.0
  - measure:
      name: passive
      duration: 20.0
      checks:
        - {name: passive_body_accel, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2}
        - {name: passive_x2, signal: x2_*, stat: rms, combine: mean, unit: m}
  - road: {restart: true}
  - mode: active
  - settle: 2.0
  - measure:
      name: active
      duration: 20.0
      checks:
        - {name: body_accel_ratio, signal: body_accel_*, stat: rms, combine: mean,
           relative_to: passive_body_accel, limits: {at_most: 0.75, marginal: 0.72},
           description: "active / passive RMS body acceleration (paper: 0.68)"}
        - {name: x2_ratio, signal: x2_*, stat: rms, combine: mean, relative_to: passive_x2,
           limits: {at_most: 1.05}}
        - {name: hardest_force_rms, signal: force_*, stat: rms, unit: N, limits: {at_most: 1500},
           description: "hardest-worked actuator's RMS force against the 1500 N rating (paper 658 N)"}
        - {name: hardest_force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000},
           description: "paper: 2745 N"}
