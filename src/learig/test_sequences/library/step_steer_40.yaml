name: step_steer_40
description: Step steer 2 deg at 40 m/s, passive, then 100 % and 50 % roll cancellation (paper 5.3, Figure 6)
rig:
  model: full_vehicle
  speed: 40.0
  road: {class: A, length: 1200, seed: 1}
steps:
  - mode: passive
  - settle: 1.0
  - step_steer: {speed: 40.0, steer_deg: 2.0, start: 0.5, ramp_time: 0.15}
  - measure:
      name: passive_step_steer
      duration: 5.0
      checks:
        - {name: passive_roll, signal: roll_deg, stat: final, unit: deg,
           limits: {in_range: [3.66, 5.50]}, description: "steady roll, paper 4.58 deg (+-20 %: at the front tyres' limit here)"}
        - {name: passive_lateral_accel, signal: lat_accel, stat: final, unit: m/s^2}
  - step_steer: {speed: 40.0, steer_deg: 0.0, start: 0.0, ramp_time: 0.5}
  - settle: 3.0
  - mode: active
  - roll_cancellation: 100
  - settle: 2.0
  - step_steer: {speed: 40.0, steer_deg: 2.0, start: 0.5, ramp_time: 0.15}
  - measure:
      name: full_cancellation
      duration: 5.0
      checks:
        - {name: roll_100pct, signal: roll_deg, stat: final, unit: deg,
           limits: {in_range: [-0.2, 0.2]}, description: "steady roll with 100 % cancellation"}
        - {name: peak_force_100pct, signal: force_*, stat: peak, unit: N,
           limits: {in_range: [2310, 3850]}, description: "peak actuator force, paper 3080 N (+-25 %)"}
        - {name: travel_100pct, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
  - step_steer: {speed: 40.0, steer_deg: 0.0, start: 0.0, ramp_time: 0.5}
  - settle: 3.0
  - roll_cancellation: 50
  - settle: 2.0
  - step_steer: {speed: 40.0, steer_deg: 2.0, start: 0.5, ramp_time: 0.15}
  - measure:
      name: half_cancellation
      duration: 5.0
      checks:
        - {name: roll_50pct_share, signal: roll_deg, stat: final, unit: "1",
           relative_to: passive_roll, limits: {in_range: [0.2, 0.8]},
           description: "steady roll as a share of the passive roll"}
        - {name: peak_force_50pct, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000},
           description: "peak actuator force, recorded against the actuator limit"}
        - {name: travel_50pct, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
