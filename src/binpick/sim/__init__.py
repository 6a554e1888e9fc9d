"""binpick.sim."""
