# Tyre scalings fitted to the paper's passive step-steer roll (section 5.3).
# Made by: python -m learig.calibration.tyre_fit --write
# Base tyre: Pacejka, Tyre and Vehicle Dynamics, 2nd ed. (2006), Table A3.1,
# 205/60R15. lambda_ky_front stands in for the front steering compliance.
lambda_mu: 0.8333333333333335
lambda_ky_front: 0.831
lambda_ky_rear: 1.0
peak_friction: 0.8250000000000002
roll_deg:
- 2.7331261641014883
- 5.0127810453156805
target_roll_deg:
- 3.03
- 4.58
speeds:
- 20.0
- 40.0
steer_deg:
- 2.0
- 2.0
