"""Data files shipped with learig: vehicle parameters, the rig DBC."""
