"""lgpc sim_plant package."""
