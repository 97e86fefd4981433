name: ride_b_road_22
description: Ride on an ISO 8608 class-B road at 22 m/s, passive then active over the same road (paper 5.2)
rig:
  model: four_corner
  speed: 22.0
  road: {class: B, length: 2000, seed: 1}
steps:
  - mode: passive
  - settle: 2.0
  - measure:
      name: passive
      duration: 20.0
      checks:
        - {name: passive_body_accel, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2,
           description: "RMS body acceleration at the strut tops, passive (mean of 4)"}
        - {name: passive_x1, signal: x1_*, stat: rms, combine: mean, unit: m,
           description: "RMS tyre deflection, passive"}
        - {name: passive_x2, signal: x2_*, stat: rms, combine: mean, unit: m,
           description: "RMS suspension deflection, passive"}
  - road: {restart: true}
  - mode: active
  - settle: 2.0
  - measure:
      name: active
      duration: 20.0
      checks:
        - name: body_accel_ratio
          signal: body_accel_*
          stat: rms
          combine: mean
          relative_to: passive_body_accel
          limits: {at_most: 0.80, marginal: 0.76}
          description: "active / passive RMS body acceleration (paper: 0.62 on its road)"
        - {name: x1_ratio, signal: x1_*, stat: rms, combine: mean, relative_to: passive_x1,
           limits: {at_most: 1.03}, description: "RMS tyre deflection held at passive"}
        - {name: x2_ratio, signal: x2_*, stat: rms, combine: mean, relative_to: passive_x2,
           limits: {at_most: 1.03}, description: "RMS suspension travel held at passive"}
        - {name: force_rms, signal: force_*, stat: rms, unit: N, limits: {at_most: 1500},
           description: "hardest actuator's RMS force against the 1500 N rating"}
        - {name: force_peak, signal: force_*, stat: peak, unit: N,
           limits: {at_most: 5000, marginal: 4000}, description: "peak actuator force"}
        - {name: time_above_2kN, signal: force_*, stat: fraction_above, threshold: 2000,
           unit: "1", limits: {at_most: 0.01}, description: "share of time above 2 kN (Figure 5)"}
