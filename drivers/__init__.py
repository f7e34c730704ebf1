"""Stand-alone robot drivers that implement the driver contract (docs/driver-contract.md)."""
