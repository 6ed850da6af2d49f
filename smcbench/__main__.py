"""`python -m smcbench` is the `smcbench` command."""
import sys

from smcbench.cli import main

sys.exit(main())
