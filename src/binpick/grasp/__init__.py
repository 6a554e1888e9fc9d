"""binpick.grasp."""
