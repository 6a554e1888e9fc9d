"""binpick.io."""
