name: sine_sweep
description: Road-input sine sweep 0.5-4 Hz (10 mm) at 20 m/s, passive then active; body-bounce transmissibility
rig:
  model: four_corner
  speed: 20.0
  road: {class: A, length: 200, seed: 1}
steps:
  - mode: passive
  - sine_sweep: {f_start: 0.5, f_end: 4.0, duration: 20.0, amplitude: 0.010}
  - measure:
      name: passive_sweep
      duration: 20.0
      checks:
        - {name: passive_sweep_accel, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2}
        - {name: passive_sweep_travel, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
  - mode: active
  - sine_sweep: {f_start: 0.5, f_end: 4.0, duration: 20.0, amplitude: 0.010}
  - measure:
      name: active_sweep
      duration: 20.0
      checks:
        - {name: sweep_accel_ratio, signal: body_accel_*, stat: rms, combine: mean,
           relative_to: passive_sweep_accel, limits: {at_most: 0.8},
           description: "active / passive RMS body acceleration over the body-bounce band"}
        - {name: active_sweep_travel, signal: x2_*, stat: peak, unit: m, limits: {at_most: 0.065}}
        - {name: active_sweep_force, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
