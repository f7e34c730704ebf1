"""The stack's summary service: listens to the bus for a whole scenario, writes summary.json."""
