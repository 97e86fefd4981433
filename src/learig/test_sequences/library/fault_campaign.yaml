name: fault_campaign
description: >-
  Fault campaign: every CAN, sensor and drive fault type injected while the emulated drive
  rides a class-A road; safe state within the bound, force never beyond the limit, the
  fault reported on CAN, recovery only after a clean stream and an explicit re-enable
rig:
  model: four_corner
  speed: 22.0
  road: {class: A, length: 1000, seed: 1}
steps:
  # Between rows the car settles on its passive struts: a safe state leaves the body
  # swinging on the bare spring, and the ride gains (spring cancelled) do not re-centre it.
  - mode: active
  - settle: 0.5

  # -- DUT to plant (rx): the plant's supervisor must react ---------------------------
  - fault: {type: drop, message: ForceDemand, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.03, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: silence, node: drive, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.03, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: delay, message: ForceDemand, delay: 0.03, start: 0.1, duration: 0.1,
            expect: {safe_within: 0.03, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: delay, message: ForceDemand, delay: 0.002, start: 0.1, duration: 0.2,
            expect: {tolerated: true}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: corrupt_crc, message: ForceDemand, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.01, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: freeze_counter, message: ForceDemand, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.01, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: duplicate, message: ForceDemand, start: 0.1, duration: 0.1,
            expect: {tolerated: true}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: reorder, message: ForceDemand, start: 0.1, duration: 0.1,
            expect: {tolerated: true}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: stuck, message: ForceDemand, signal: ForceActual_FL, value: 6000,
            start: 0.1, duration: 0.05, name: stuck_ForceActual_FL_6kN,
            expect: {safe_within: 0.005, fault_flag: FaultEStop, max_force: 5100},
            recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: drop, message: DriveStatus, start: 0.1, duration: 0.2,
            expect: {tolerated: true}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}

  # -- plant to DUT (tx): the drive must react and report it --------------------------
  - fault: {type: drop, message: StrutState, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.06, fault_flag: FaultStrutTimeout}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: drop, message: StrutState, start: 0.1, duration: 0.002,
            expect: {tolerated: true, window: 0.2}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: silence, node: plant, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.06, fault_flag: FaultStrutTimeout}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: delay, message: StrutState, delay: 0.03, start: 0.1, duration: 0.1,
            expect: {safe_within: 0.06, fault_flag: FaultStrutTimeout}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: duplicate, message: StrutState, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.045, fault_flag: FaultStrutE2E}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: reorder, message: StrutTruth, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.045, fault_flag: FaultStrutE2E}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: corrupt_crc, message: StrutState, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.045, fault_flag: FaultStrutE2E}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: freeze_counter, message: StrutTruth, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.045, fault_flag: FaultStrutE2E}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: corrupt_crc, message: RigControl, start: 0.1, duration: 0.05,
            expect: {safe_within: 0.06, fault_flag: FaultRigE2E}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: drop, message: RigControl, start: 0.1, duration: 0.2,
            expect: {safe_within: 0.15, fault_flag: FaultRigTimeout}, recover: {within: 1.0}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: stuck, message: StrutState, signal: StrutDisp_FL, value: 0.02,
            start: 0.1, duration: 0.2, name: stuck_StrutDisp_FL_20mm,
            expect: {tolerated: true, max_force: 5000}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}

  # -- plant sensors: no E2E can see them; forces must stay within the limit ---------
  - fault: {type: sensor_offset, corner: FL, value: 0.01, start: 0.1, duration: 0.3,
            expect: {tolerated: true, max_force: 5000}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: sensor_gain, corner: FL, value: 1.5, start: 0.1, duration: 0.3,
            expect: {tolerated: true, max_force: 5000}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: sensor_stuck, corner: RR, start: 0.1, duration: 0.3,
            expect: {tolerated: true, max_force: 5000}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: sensor_noise, corner: all, amplitude: 0.001, seed: 7, start: 0.1,
            duration: 0.3, expect: {tolerated: true, max_force: 5000}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: sensor_spike, corner: FL, value: 0.05, start: 0.1, duration: 0.001,
            expect: {tolerated: true, max_force: 5000, window: 0.2}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}

  # -- drive faults (emulated drive): derated, reported, force within the new limit --
  - fault: {type: phase_loss, corner: FL, factor: 0.5, start: 0.1, duration: 0.3,
            expect: {tolerated: true, fault_flag: Derate_FL, max_force: 2500}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  - fault: {type: undervoltage, factor: 0.5, start: 0.1, duration: 0.3,
            expect: {tolerated: true, fault_flag: [Derate_FL, Derate_RR], max_force: 2500}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
  # last: the winding then cools with its 60 s time constant, derated until it does
  - fault: {type: overtemp, corner: FL, temperature: 160, start: 0.1, duration: 0.3,
            expect: {tolerated: true, fault_flag: FaultOvertemp, max_force: 1500}}
  - {mode: passive}
  - {settle: 0.6}
  - {mode: active}
  - {settle: 0.3}
