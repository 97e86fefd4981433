# Vehicle parameters of the paper's Jaguar XJ 3.5 (MY2002), Table 1, in SI units.
#
# Unit slips in the paper's Table 1, fixed here:
#  - tyre stiffness is printed "1.8e5 N/mm"; it is 1.8e5 N/m (180 N/mm). 1.8e5 N/mm
#    would put the wheel-hop mode near 2 kHz instead of the usual ~10 Hz.
#  - damping is printed "Nms mm^-1" (1.00, 1.13); that is N·s/mm, so 1000 and 1130 N·s/m.
#  - spring and anti-roll-bar rates are N/mm; here N/m. The anti-roll-bar rate is the
#    rate seen at the wheel for opposite wheel motion.
#  - "Mass Distribution 52:48" is front:rear of the total mass.
vehicle:
  total_mass: 1838.0          # kg
  front_mass_fraction: 0.52   # -
  body_mass: 1665.0           # kg, sprung
  wheel_mass: 43.13           # kg, unsprung, per corner
  roll_inertia: 734.0         # kg m^2 (Ixx)
  pitch_inertia: 3983.0       # kg m^2 (Iyy)
  yaw_inertia: 4240.0         # kg m^2 (Izz)
  product_of_inertia_xz: -15.6  # kg m^2 (Ixz), may be negative
  wheelbase: 3.03             # m
  cg_height: 0.54             # m
  track_front: 1.56           # m
  track_rear: 1.56            # m
  roll_centre_height_front: 0.08  # m
  roll_centre_height_rear: 0.12   # m
  damping_front: 1000.0       # N s/m, passive damper
  damping_rear: 1130.0        # N s/m
  spring_rate_front: 20100.0  # N/m, passive spring
  spring_rate_rear: 22700.0   # N/m
  tyre_stiffness: 180000.0    # N/m
  tyre_damping: 0.0           # N s/m
  anti_roll_bar_front: 14400.0  # N/m at the wheel
  anti_roll_bar_rear: 3110.0    # N/m at the wheel
  gravity: 9.81               # m/s^2

# The LEA strut (paper section 2 and 5.1). The spring replaces the passive one and the
# actuator supplies all damping (b_s = 0).
strut:
  spring_rate: 30000.0        # N/m, the selected 30 N/mm coil spring
  travel_bump: 0.065          # m
  travel_rebound: 0.065       # m

actuator:
  delay: 0.010                # s, pure transport delay (paper 3.1)
  bandwidth: 100.0            # Hz, first-order lag corner (paper 3.1)
  peak_force: 5000.0          # N, thrust limit (paper 2.1, Figure 2)
  rms_force_rating: 1500.0    # N, continuous rating (paper: 1500 to 2000 N)
  # Not published in the paper; assumed for the power model: a 5000 N peak at 50 A,
  # and a winding resistance that gives tens of watts of copper loss at the paper's
  # ~500 N RMS ride force (paper: "around 50 W RMS").
  force_constant: 100.0       # N/A
  winding_resistance: 1.5     # ohm, single-phase equivalent for P_cu = R (F/kf)^2
