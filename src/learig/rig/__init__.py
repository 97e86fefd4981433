"""The rig: configuration, orchestration, the safety supervisor and the CLI.

The only part allowed to import all the others.
"""
