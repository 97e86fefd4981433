"""learig: hardware-in-the-loop test rig for the LEA active-suspension strut.

The package is laid out after the architecture brief:

``plant_rt``
    The vehicle and road physics (``plant_rt.physics``, I/O-free) and the
    fixed-rate plant loop.
``calibration``
    Gain synthesis (LQR ride control), spring-rate selection and calibration
    records.
``drivers``
    The CAN contract (DBC, codec, E2E, bus factory) and the emulated LEA drive.
``rig``
    Configuration, orchestration and the ``learig`` command line.
``benchmarks``
    The ``learig bench`` figures.
"""

from importlib.metadata import PackageNotFoundError, version

from learig import jitcache

jitcache.configure()  # numba's cache in a per-user folder, set before numba is imported

try:
    __version__ = version("learig")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
