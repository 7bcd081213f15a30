"""sccdc: state constraint control with disturbance compensation."""

__version__ = "0.1.0"
