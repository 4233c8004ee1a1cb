"""rover-drake: RoVer verifier-guided test-time scaling for robot policies, in Drake."""

__version__ = "0.1.0"
