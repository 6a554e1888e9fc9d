"""binpick.egi."""
