"""`python -m apfcli` runs the apf command line."""

from apfcli.cli import main

main()
