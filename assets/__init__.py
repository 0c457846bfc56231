"""Hand-written MJCF assets shipped with mjnav (see ``mjcf/``)."""
