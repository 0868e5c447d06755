"""Print the Khepera fidelity table and draw its curves; exit 1 if any check misses.

    python tools/fidelity.py [--seed N] [--model path/to/arena.xml] [--out FOLDER]

The same as `emorl fidelity`: the checks, references and tolerances live in
`emorl.world.fidelity` (the tests assert the same table); this script only runs it.
"""

from __future__ import annotations

import sys

from emorl.cli import main

if __name__ == "__main__":
    main(["fidelity", *sys.argv[1:]])
