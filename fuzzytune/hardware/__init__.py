"""The robot head: driver interface, CANopen backend, simulated drives, safety guard."""
