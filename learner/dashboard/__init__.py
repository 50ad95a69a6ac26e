"""``lgpc dashboard``: a live web page of a campaign store and its loops (docs/dashboard.md)."""
