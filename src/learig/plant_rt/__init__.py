"""The plant: vehicle and road physics (:mod:`learig.plant_rt.physics`, I/O-free)
and, around it, the fixed-rate plant loop."""
