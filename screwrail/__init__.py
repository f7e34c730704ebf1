"""screwrail: constraint-aware teleoperation for torque-controlled arms.

The `screwrail` package holds the glue shared by every service: the command line,
configuration and the launcher. Math lives in `se3`, messages in `schemas`, robot
descriptions in `robots`, and each service's pure core and thin node in `services.*`.
"""

__version__ = "0.1.0"
