"""``python -m nnfdi.cli``: the ``nnfdi`` command line."""

import sys

from nnfdi.cli import main

sys.exit(main())
