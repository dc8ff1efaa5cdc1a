"""Files: the MCAP log (ROS 2 CDR) and its readers, and the run folder (atomic, strict JSON)."""
