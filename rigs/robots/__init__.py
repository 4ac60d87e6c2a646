"""Which robots: the documented family of plausible robots and the mismatch of a "real"
robot against the controller's model.

May import: :mod:`fmu_src.model`."""
