"""Controllers that run in the drive (emulated or real) and in offline simulation.

I/O-free and plant-free: a controller sees only the signals the CAN contract
carries, so the emulated drive and :mod:`learig.plant_rt.offline` run the same
code.
"""
