"""`python -m dct`: the dct command line."""

from dct.cli.main import main

main()
