"""Sweeps: train environments x methods x seeds, attack every agent, pick median agents.

Modules: :mod:`~samdp.deep.sweep.spec` (the YAML spec), :mod:`~samdp.deep.sweep.plan` (its trials),
:mod:`~samdp.deep.sweep.selection` (the median agent),
:mod:`~samdp.deep.sweep.trials` (running one trial), :mod:`~samdp.deep.sweep.kinds` and
:mod:`~samdp.deep.sweep.deep_trials` (what a trial computes), :mod:`~samdp.deep.sweep.backends`
(where trials run), :mod:`~samdp.deep.sweep.runner` (the driver: stages in order),
:mod:`~samdp.deep.sweep.setups` (setups, their planned trials and selected agents),
:mod:`~samdp.deep.sweep.records` (trial folders and ``results.jsonl``),
:mod:`~samdp.deep.sweep.lock` (one sweep per folder), :mod:`~samdp.deep.sweep.summary`
(``summary.json`` and its table), :mod:`~samdp.deep.sweep.progress` (finished and remaining
trials), :mod:`~samdp.deep.sweep.command` (the command), :mod:`~samdp.deep.sweep.adopt` (adopting
finished training runs; its command :mod:`~samdp.deep.sweep.adopt_command`) and
:mod:`~samdp.deep.sweep.remeasure` (measuring again under new code).

Entry points: ``python -m samdp.deep.sweep SPEC.yaml`` and ``python -m samdp.deep.sweep.adopt``.
"""
