"""The CAN contract and the emulated LEA drive/controller.

One module per concern:

``database``
    The rig DBC (``learig/data/learig_rig.dbc``), read with cantools, and the
    learig conventions on it (cycle times, E2E layout and data ids).
``codec``
    Precompiled encode/decode of each message for the hot loop, byte for byte
    the same as cantools.
``e2e``
    AUTOSAR E2E Profile 5 protection and the receiver state machine.
``bus``
    The bus factory (socketcan, virtual, udp_multicast) and the monitor that
    logs error frames and bus-state changes.
``budget``
    Worst-case bus load with bit stuffing, classic CAN and CAN FD.
``endpoint``
    A message's codec with its E2E side: protected send and receive.
``rigside``
    The rig's (plant's) side of the contract: its frames out, the drive's in.
``thermal``
    The winding thermal model and its derating.
``emulated``
    The emulated drive/controller (I/O-free core and the bus node around it).
``harness``
    Scripted rig frames against the emulated drive in lockstep on a virtual bus.
``logdecode``
    Decoding of CAN logs (.asc, .blf, .log) into signals.

Nothing here imports the plant (:mod:`learig.plant_rt` physics or loop): the
DUT side knows only the bus.
"""
