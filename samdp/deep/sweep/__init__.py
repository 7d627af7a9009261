"""Sweeps: train environments x methods x seeds, attack every agent, pick median agents.

Modules: :mod:`~samdp.deep.sweep.spec` (the YAML spec), :mod:`~samdp.deep.sweep.plan` (its trials),
:mod:`~samdp.deep.sweep.selection` (the median agent),
:mod:`~samdp.deep.sweep.trials` (running one trial), :mod:`~samdp.deep.sweep.kinds` and
:mod:`~samdp.deep.sweep.deep_trials` (what a trial computes), :mod:`~samdp.deep.sweep.backends`
(where trials run), :mod:`~samdp.deep.sweep.runner` (the driver) and
:mod:`~samdp.deep.sweep.adopt` (adopting finished training runs).

Entry points: ``python -m samdp.deep.sweep SPEC.yaml`` and ``python -m samdp.deep.sweep.adopt``.
"""
