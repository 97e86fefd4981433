"""Vehicle and road physics. I/O-free: nothing here touches CAN, Zenoh, MCAP or files.

One module per physical model: :mod:`road` (ISO 8608 profiles),
:mod:`quarter_car` (the paper's four-state quarter car), :mod:`corner`
(one strut corner with the LEA in it, stepped). The LEA model itself is
:mod:`learig.lea`, shared with the emulated drive.
"""
