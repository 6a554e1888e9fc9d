"""binpick.segment."""
