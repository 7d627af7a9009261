"""``python -m samdp.deep.sweep SPEC.yaml ...``: see :mod:`samdp.deep.sweep.runner`."""

import sys

from samdp.deep.sweep.runner import main

sys.exit(main())
