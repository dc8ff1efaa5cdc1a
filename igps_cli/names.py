"""The sensors' names, in one place.

Each is a scenario key (``sensors.<name>``), a sensor of the Kalman filter, a log frame and the prefix of
its counters in summary.json.
"""

ENCODER = "encoder"
IGPS = "igps"
