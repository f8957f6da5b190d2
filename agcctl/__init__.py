"""agcctl: controller suite for battery energy storage in AGC frequency regulation."""

__version__ = "0.1.0"
