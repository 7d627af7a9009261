"""Filming episodes: record one (:mod:`.episode`), draw its frames offscreen (:mod:`.frames`), write
videos, filmstrips and plots (:mod:`.media`). The library call is
:func:`samdp.deep.workflows.rendering.render`; the command is ``python -m samdp.deep.render``."""
