"""Workflows by name, the library calls the commands are thin layers over: training
(:mod:`.training`), one attack (:mod:`.attack_run`), every attack on one agent
(:mod:`.attack_suite`), the one episode loop (:mod:`.episodes`), a worst case of any policy
(:mod:`.robustness_eval`), an attack inside your own loop (:mod:`.wrappers`), seeing an attack
(:mod:`.rendering`) and the one table formatter (:mod:`.table`)."""
