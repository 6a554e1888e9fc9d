"""binpick.eval."""
