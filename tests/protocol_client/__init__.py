"""A loop-protocol client written from docs/protocol.md alone (no lgpc imports)."""
