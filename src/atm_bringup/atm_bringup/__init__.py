"""atm_bringup: launch files, parameters and the demo of the ATM decision-support graph."""

__version__ = "0.1.0"
__all__ = ["__version__"]
