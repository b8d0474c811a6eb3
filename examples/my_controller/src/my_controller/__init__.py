"""An example controller for dct, outside the dct package (see README.md)."""
