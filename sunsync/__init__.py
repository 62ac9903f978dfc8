"""sunsync: Sun-synchronous robotic exploration.

The application package: the CLI, the mission runner that wires the world to
the robot stack, and reports. Subsystems live in `sunsync.datasets`,
`sunsync.sim`, `sunsync.planning`, `sunsync.localization`,
`sunsync.perception` and `sunsync.navigation`.
"""

__version__ = "0.1.0"
