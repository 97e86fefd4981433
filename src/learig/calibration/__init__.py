"""Controller design and calibration: LQR ride control, spring-rate selection."""
