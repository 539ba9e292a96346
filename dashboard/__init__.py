"""The terminal dashboard (SPEC 7)."""
