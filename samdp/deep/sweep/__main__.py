"""``python -m samdp.deep.sweep SPEC.yaml ...``: see :mod:`samdp.deep.sweep.command`."""

import sys

from samdp.deep.sweep.command import main

sys.exit(main())
