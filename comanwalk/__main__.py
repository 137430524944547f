"""`python -m comanwalk` runs the command-line interface."""

from comanwalk.cli import main

main()
