"""lgpc rt_loop package."""
