"""operator_bridge."""
