name: drive_roll_100
description: Synthetic B-road drive with corners (mean 22 m/s), passive then ride + 100 % roll cancellation (paper 5.3, Figure 7)
rig:
  model: full_vehicle
  speed: 22.0
  road: {class: B, length: 3000, seed: 1}
# The paper's drive was logged; ours is synthetic. Its severity is set from the
# paper's passive figure only: a driver accepting 3.4 m/s^2 in corners (instead of
# the generator's 4.0) gives about the paper's 1.43 deg passive RMS roll.
steps:
  - mode: passive
  - drive: {synthetic: {seed: 1, duration: 40, lateral_accel: 3.4}}
  - measure:
      name: passive_drive
      duration: 40.0
      checks:
        - {name: passive_rms_roll, signal: roll_deg, stat: rms, unit: deg,
           description: "RMS roll, paper 1.43 deg on its drive"}
  - mode: active
  - roll_cancellation: 100
  - drive: {synthetic: {seed: 1, duration: 40, lateral_accel: 3.4}}
  - measure:
      name: active_drive
      duration: 40.0
      checks:
        - {name: roll_ratio, signal: roll_deg, stat: rms, relative_to: passive_rms_roll,
           limits: {at_most: 0.30}, description: "active / passive RMS roll (paper 0.175: 82.5 % less)"}
        - {name: drive_force_rms, signal: force_*, stat: rms, unit: N, limits: {at_most: 1500},
           description: "hardest actuator RMS force (paper 1259 N)"}
        - {name: drive_force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000},
           description: "paper 2576 N"}
        - {name: drive_max_travel, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
