# Valve bits: what every controller's update() returns and every board drives.
# Charge and discharge are never set together (safety.py enforces it).

from shared.compat import const

CLOSED = const(0)
CHARGE = const(1)
DISCHARGE = const(2)
