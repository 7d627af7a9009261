"""The PPO engine: the trainer (:mod:`.ppo`), its networks (:mod:`.networks`), rollout storage and
GAE (:mod:`.rollout`), observation and reward normalisation (:mod:`.normalize`), the config
(:mod:`.config`, presets in ``samdp/deep/configs/``), the numpy fast path of the MLP update
(:mod:`.numpy_ppo`) and the thread count (:mod:`.threads`). Every robust training method of
:mod:`samdp.deep.methods` is a subclass of its trainer."""
