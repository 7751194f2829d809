"""Models of the wave-preview NMPC study (Walker & Giorgio-Serchi): plain Python, no FMI.

Subpackages, one concern each:

- ``waves``      irregular sea, dispersion, particle kinematics, wave loads tau_E
- ``vehicle``    BlueROV2 Heavy 3-DoF dynamics, thrusters, sensors
- ``estimation`` extended Kalman filter
- ``reference``  the square mission
- ``control``    controllers (C-PD, ...)
- ``fmi``        the thin pythonfmu adapter layer and the FMU build

Shared by all: ``parameters`` (Table II), ``frames`` (the one place where frames are
converted), ``checks`` (input validation).
"""

# The package's version (pyproject.toml reads it from here): every FMU's model description and
# every run's summary.json carry it. The scheme: CHANGELOG.md.
__version__ = "0.2.0.dev0"
