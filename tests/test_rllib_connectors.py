"""The lean RLlib connectors (agents/rllib_connectors.py) give what RLlib's default pipelines give,
on real RLlib episodes and the agent's real RLModule: the same observations and actions to and from
the envs, the same GAE value targets, and a train batch of the real steps only."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("ray.rllib")
pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from ray.rllib.core.columns import Columns  # noqa: E402
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModule  # noqa: E402
from ray.rllib.core.rl_module.rl_module import DEFAULT_MODULE_ID  # noqa: E402
from ray.rllib.env.single_agent_episode import SingleAgentEpisode  # noqa: E402

from agents.presets import preset  # noqa: E402
from agents.rllib_connectors import ActionsToEnv, ObsToModule, PPOTrainBatch  # noqa: E402
from agents.wrappers import DropInfos, scaled_feature_space  # noqa: E402

OBS_SPACE, ACT_SPACE = scaled_feature_space(), gym.spaces.Box(-1.0, 1.0, (4,), np.float32)


def _module():
    import dataclasses

    from agents.rllib_module import DijitRLModule

    torch.manual_seed(0)
    p = dataclasses.asdict(preset("features").ppo)
    return DijitRLModule(
        observation_space=OBS_SPACE, action_space=ACT_SPACE, model_config={"agent": "features", "ppo": p}
    )


def _episodes(rng, numpy=True):
    """Finished episodes (terminated), an unfinished chunk, and a chunk cut from a longer episode
    (it carries a lookback step), as an env runner returns them (numpy) or steps them."""

    def obs():
        return {k: rng.uniform(-1, 1, s.shape).astype(np.float32) for k, s in OBS_SPACE.spaces.items()}

    def steps(episode, n, terminate):
        for i in range(n):
            a = rng.uniform(-1.5, 1.5, 4).astype(np.float32)
            extra = {Columns.ACTION_LOGP: np.float32(rng.normal()), Columns.ACTION_DIST_INPUTS: rng.normal(size=8)}
            episode.add_env_step(
                obs(), a, float(rng.normal(-3, 1)), terminated=terminate and i == n - 1, extra_model_outputs=extra
            )
        return episode

    def started():
        episode = SingleAgentEpisode(observation_space=OBS_SPACE, action_space=ACT_SPACE)
        episode.add_env_reset(obs())
        return episode

    chunks = [steps(started(), n, True) for n in (2, 2, 1, 3)] + [steps(started(), 2, False)]
    long = steps(started(), 3, False)
    chunks.append(steps(long.cut(len_lookback_buffer=1), 2, True))
    return [c.to_numpy() for c in chunks] if numpy else chunks


def _rllib_learner_batch(module, episodes, gamma, lambda_):
    """PPO's default learner pipeline (as PPOLearner builds it) on `episodes`."""
    import copy

    from ray.rllib.connectors.learner import (
        AddColumnsFromEpisodesToTrainBatch,
        AddObservationsFromEpisodesToBatch,
        AddOneTsToEpisodesAndTruncate,
        BatchIndividualItems,
        GeneralAdvantageEstimation,
        LearnerConnectorPipeline,
        NumpyToTensor,
    )

    pipeline = LearnerConnectorPipeline(
        connectors=[
            AddOneTsToEpisodesAndTruncate(),
            AddObservationsFromEpisodesToBatch(as_learner_connector=True),
            AddColumnsFromEpisodesToTrainBatch(),
            BatchIndividualItems(),
            NumpyToTensor(as_learner_connector=True),
            GeneralAdvantageEstimation(gamma=gamma, lambda_=lambda_),
        ]
    )
    return pipeline(rl_module=module, batch={}, episodes=copy.deepcopy(episodes))[DEFAULT_MODULE_ID]


@pytest.mark.parametrize("gamma, lambda_", [(0.0, 0.95), (0.9, 0.95)])
def test_the_train_batch_has_rllibs_value_targets_on_the_real_steps_only(gamma, lambda_):
    module = MultiRLModule()
    module.add_module(DEFAULT_MODULE_ID, _module())
    episodes = _episodes(np.random.default_rng(3))
    ours = PPOTrainBatch(gamma=gamma, lambda_=lambda_)(rl_module=module, batch={}, episodes=episodes)
    ours = ours[DEFAULT_MODULE_ID]
    theirs = _rllib_learner_batch(module, episodes, gamma, lambda_)
    real = theirs[Columns.LOSS_MASK].numpy()
    steps = sum(len(e) for e in episodes)
    assert len(ours[Columns.ACTIONS]) == steps == real.sum() and len(real) == steps + len(episodes)
    for key in (Columns.ACTIONS, Columns.ACTION_LOGP, Columns.ACTION_DIST_INPUTS, "value_targets"):
        np.testing.assert_allclose(ours[key].numpy(), theirs[key].numpy()[real], rtol=1e-5, atol=1e-5, err_msg=key)
    for key in OBS_SPACE.spaces:
        np.testing.assert_array_equal(ours[Columns.OBS][key].numpy(), theirs[Columns.OBS][key].numpy()[real])
    advantages = ours["advantages"].numpy()
    assert abs(advantages.mean()) < 1e-5 and advantages.std() == pytest.approx(1.0, abs=1e-4)


def _rllib_runner_pipelines():
    from ray.rllib.connectors.env_to_module import (
        AddObservationsFromEpisodesToBatch,
        BatchIndividualItems,
        EnvToModulePipeline,
        NumpyToTensor,
    )
    from ray.rllib.connectors.module_to_env import (
        GetActions,
        ListifyDataForVectorEnv,
        ModuleToEnvPipeline,
        NormalizeAndClipActions,
        RemoveSingleTsTimeRankFromBatch,
        TensorToNumpy,
        UnBatchToIndividualItems,
    )

    to_module = EnvToModulePipeline(
        connectors=[AddObservationsFromEpisodesToBatch(), BatchIndividualItems(), NumpyToTensor()],
        input_observation_space=OBS_SPACE,
        input_action_space=ACT_SPACE,
    )
    to_env = ModuleToEnvPipeline(
        connectors=[
            GetActions(),
            TensorToNumpy(),
            UnBatchToIndividualItems(),
            RemoveSingleTsTimeRankFromBatch(),
            NormalizeAndClipActions(normalize_actions=True, clip_actions=False),
            ListifyDataForVectorEnv(),
        ],
        input_observation_space=OBS_SPACE,
        input_action_space=ACT_SPACE,
    )
    return to_module, to_env


@pytest.mark.parametrize("explore", [True, False])
def test_the_runner_connectors_give_rllibs_observations_and_actions(explore):
    module = _module()
    rng = np.random.default_rng(5)
    episodes = _episodes(rng, numpy=False)[-3:]
    latest = [e.get_observations(-1) for e in episodes]
    to_module, to_env = _rllib_runner_pipelines()
    shared = {}  # what RLlib's env-to-module pipeline tells its module-to-env one
    theirs_in = to_module(rl_module=module, batch={}, episodes=episodes, explore=explore, shared_data=shared)
    ours_in = ObsToModule()(rl_module=module, batch={}, episodes=episodes, explore=explore, obs=latest)
    for key in OBS_SPACE.spaces:
        torch.testing.assert_close(ours_in[Columns.OBS][key], theirs_in[Columns.OBS][key])
    with torch.no_grad():
        module.net.mean.bias.fill_(0.9)  # means near the edge: some sampled actions leave [-1, 1]
        forward = module.forward_exploration(ours_in) if explore else module.forward_inference(ours_in)
    torch.manual_seed(7)
    theirs = to_env(rl_module=module, batch=dict(forward), episodes=episodes, explore=explore, shared_data=shared)
    torch.manual_seed(7)
    ours = ActionsToEnv()(rl_module=module, batch=dict(forward), episodes=episodes, explore=explore)
    for key in (Columns.ACTIONS, Columns.ACTIONS_FOR_ENV, Columns.ACTION_LOGP, Columns.ACTION_DIST_INPUTS):
        np.testing.assert_allclose(np.asarray(ours[key]), np.asarray(theirs[key]), rtol=1e-6, err_msg=key)
    assert np.abs(ours[Columns.ACTIONS_FOR_ENV]).max() <= 1.0
    if explore:
        assert np.abs(ours[Columns.ACTIONS]).max() > 1.0  # stored unclipped, as RLlib stores them


def test_drop_infos_keeps_everything_but_the_info():
    from agents.envs import make_env

    config = preset("features")
    plain, dropped = make_env(config, 0, training=True), DropInfos(make_env(config, 0, training=True))
    try:
        (o1, i1), (o2, i2) = plain.reset(seed=4), dropped.reset(seed=4)
        assert i1 and i2 == {} and all(np.array_equal(o1[k], o2[k]) for k in o1)
        action = np.full(4, 0.3, np.float32)
        s1, s2 = plain.step(action), dropped.step(action)
        assert s1[4] and s2[4] == {} and s1[1:4] == s2[1:4] and all(np.array_equal(s1[0][k], s2[0][k]) for k in s1[0])
    finally:
        plain.close()
        dropped.close()
