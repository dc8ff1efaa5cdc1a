"""igps: simulated iGPS feedback experiments on a UR5."""
