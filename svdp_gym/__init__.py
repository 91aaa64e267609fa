"""svdp-gym: the SvDP hydraulic actuator of the thesis as a Gymnasium environment."""
__version__ = "0.1.0"
