"""binpick.report."""
