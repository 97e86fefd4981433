name: bump
description: A 40 mm cosine bump at 10 m/s, passive then active; travel and force within limits
rig:
  model: four_corner
  speed: 10.0
  road: {class: A, length: 200, seed: 1}
steps:
  - mode: passive
  - bump: {height: 0.04, length: 1.0, at: 5.0}
  - measure:
      name: passive_bump
      duration: 4.0
      checks:
        - {name: passive_peak_accel, signal: body_accel_*, stat: peak, unit: m/s^2}
        - {name: passive_peak_travel, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
  - mode: active
  - bump: {height: 0.04, length: 1.0, at: 5.0}
  - measure:
      name: active_bump
      duration: 4.0
      checks:
        - {name: active_peak_travel, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
        - {name: active_peak_force, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
        - {name: active_vdv_ratio, signal: body_accel_FL, stat: vdv, unit: "1",
           relative_to: passive_peak_accel, description: "VDV over the passive peak (recorded)"}
