"""``python -m samdp.deep.sweep SPEC.yaml ...``: see :mod:`samdp.deep.sweep.runner`."""

import sys

from .runner import main

sys.exit(main())
