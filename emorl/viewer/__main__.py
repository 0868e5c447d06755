"""`python -m emorl.viewer PATH ...`: the same as `emorl view PATH ...`."""

import sys

from emorl.viewer.cli import main

main(sys.argv[1:])
