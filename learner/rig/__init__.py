"""Operating a loop from the command line (``lgpc rig``): a session, laws, replays, zeros, tap checks."""
