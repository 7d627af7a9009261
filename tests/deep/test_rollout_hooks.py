"""PPO's rollout tells its observation hook each call's role and environments (no guessing)."""

import numpy as np
from conftest import tiny_config

from samdp.deep.engine.ppo import ObsRole, PPOTrainer
from samdp.deep.methods.atla_ppo import PerturbedRolloutsMixin

OFFSET = {ObsRole.ACT: 0.0, ObsRole.FINAL: 100.0, ObsRole.NEXT: 1000.0}


class Recording(PPOTrainer):
    """Marks each perturbed observation with its role's offset and records every call."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.calls = []

    def perturb_obs(self, obs_norm, role, envs):
        self.calls.append((role, envs.tolist(), obs_norm.shape, int(self.obs_norm.rms.count),
                           self.iteration, obs_norm.copy()))
        return obs_norm + OFFSET[role]


def test_roles_and_envs_of_every_hook_call():
    # Pendulum: 200-step time limit, so with 2 envs x 128 steps x 2 rollouts both envs truncate
    cfg = tiny_config(num_envs=2, num_steps=128, total_steps=512)
    tr = Recording(cfg)
    bufs = []
    for _ in range(2):
        bufs.append(tr.collect()[0])
    calls = tr.calls
    acts = [c for c in calls if c[0] is ObsRole.ACT]
    finals = [c for c in calls if c[0] is ObsRole.FINAL]
    nexts = [c for c in calls if c[0] is ObsRole.NEXT]
    assert len(acts) == 2 * 128 and len(nexts) == 2 and len(finals) == 2  # one end per env
    assert all(c[1] == [0, 1] and c[2] == (2, 3) for c in acts + nexts)
    assert sorted(c[1] for c in finals) == [[0], [1]] and all(c[2] == (1, 3) for c in finals)
    # the normaliser is updated (by both envs' observations) exactly before each ACT call
    counts = [c[3] for c in calls]
    for i, c in enumerate(calls):
        prev = counts[i - 1] if i else 0
        if c[0] is ObsRole.ACT:
            assert c[3] - prev == 2 or (i == 0 and c[3] >= 2)
        else:
            assert c[3] == prev
    # what the hook returned went where its role says: acted-on/stored, final successor, last
    # successor
    buf = bufs[1]
    assert np.all(np.abs(buf.obs) <= 10.0 + 1e-6)  # ACT: no offset, within the clip
    assert np.all(buf.next_obs[-1] >= 1000.0 - 10.0)  # NEXT
    ends = np.argwhere(buf.done_t)
    assert len(ends) == 2
    for t, n in ends:
        if t < len(buf.obs) - 1:
            assert np.all(buf.next_obs[t, n] >= 100.0 - 10.0) and \
                np.all(buf.next_obs[t, n] <= 100.0 + 10.0)  # FINAL
    tr.close()


class MixinRecording(PerturbedRolloutsMixin, PPOTrainer):
    def __init__(self, cfg):
        super().__init__(cfg)
        self._perturb_setup()
        self.acts, self.aux = [], []

    def _perturb_act(self, obs_norm, episode_start):
        self.acts.append(episode_start.copy())
        return obs_norm

    def _perturb_aux(self, obs_norm, envs):
        self.aux.append(envs.tolist())
        return obs_norm


def test_perturbed_rollouts_mixin_routes_by_role():
    cfg = tiny_config(num_envs=2, num_steps=128, total_steps=512)
    tr = MixinRecording(cfg)
    tr.collect()
    clean_first = tr.last_clean_obs.copy()
    buf, _ = tr.collect()
    assert len(tr.acts) == 256 and tr.acts[0].all() and not tr.acts[1].any()
    # second rollout: each env's episode ends at step 200 (index 71 of the rollout), the next
    # acting step is an episode start
    assert tr.acts[128 + 72].all()
    assert sorted(tr.aux) == [[0], [0, 1], [0, 1], [1]]  # 2 NEXT calls, 1 FINAL per env
    np.testing.assert_array_equal(tr.last_clean_obs, buf.obs)  # identity perturbation
    assert not np.array_equal(clean_first, tr.last_clean_obs)
    tr.close()
