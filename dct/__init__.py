"""dct: MARL platoon control over imperfect V2V radio."""

__version__ = "0.1.0"
