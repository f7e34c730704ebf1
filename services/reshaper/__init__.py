"""reshaper."""
