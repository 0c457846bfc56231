"""dm_control composer tasks of mjnav."""
