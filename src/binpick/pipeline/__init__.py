"""binpick.pipeline."""
