"""trackcal: vertical track geometry from axle-box accelerations of in-service trains."""

__version__ = "0.1.0"
