"""CleanRL's SAC (``cleanrl/sac_continuous_action.py`` of vwxyzjn/cleanrl, v1.0: Huang et al.,
"CleanRL: High-quality Single-file Implementations of Deep Reinforcement Learning Algorithms",
JMLR 23(274), 2022), written as one function against a ttfs environment.

The algorithm is the script's, line for line where it matters: its actor (a tanh-squashed
Gaussian whose log-std is squashed into [-5, 2]), twin soft Q-networks with Polyak targets,
uniform random actions for ``learning_starts`` steps, one critic update a step, ``policy_frequency``
actor (and temperature) updates every ``policy_frequency`` steps, the temperature tuned to the
target entropy -dim(a) from log alpha = 0 (alpha 1: the script has no knob for it), SB3's replay
buffer without time-out handling, the truncated episode's last observation taken from the
vector env's ``final_obs``. What changes: the script's command-line arguments are this function's
keyword arguments, the hidden width (256 in the script) is a parameter, the env is the ttfs
native vector env of one lane (``AutoresetMode.SAME_STEP``, as the script's gymnasium 0.29), and
the run keeps an actor snapshot every ``snapshot_every`` steps instead of logging to TensorBoard,
and the replay buffer stores the env's reward times ``reward_scale`` (1: the reward as it is),
plus ``failure_reward`` on a step that terminated (0: none, the script's).
"""
from __future__ import annotations

import random
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torch.optim as optim
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.buffers import ReplayBuffer

LOG_STD_MAX = 2
LOG_STD_MIN = -5


class SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim + act_dim, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.fc3 = nn.Linear(hidden, 1)

    def forward(self, x, a):
        x = torch.cat([x, a], 1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x)


class Actor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: int, low, high):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.fc_mean = nn.Linear(hidden, act_dim)
        self.fc_logstd = nn.Linear(hidden, act_dim)
        self.register_buffer("action_scale", torch.tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("action_bias", torch.tensor((high + low) / 2.0, dtype=torch.float32))

    def forward(self, x):
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        mean = self.fc_mean(x)
        log_std = torch.tanh(self.fc_logstd(x))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        return mean, log_std

    def get_action(self, x):
        mean, log_std = self(x)
        std = log_std.exp()
        normal = torch.distributions.Normal(mean, std)
        x_t = normal.rsample()
        y_t = torch.tanh(x_t)
        action = y_t * self.action_scale + self.action_bias
        log_prob = normal.log_prob(x_t)
        log_prob -= torch.log(self.action_scale * (1 - y_t.pow(2)) + 1e-6)
        log_prob = log_prob.sum(1, keepdim=True)
        mean = torch.tanh(mean) * self.action_scale + self.action_bias
        return action, log_prob, mean

    def mean_layers(self):
        """The deterministic action's layers as ``(W [out, in], b [out])`` NumPy pairs: with
        the [0, 1] action space (scale 0.5, bias 0.5) the mean action is
        ``(tanh(fc_mean(...)) + 1) / 2``, a flight policy's form (``ttfs.Policy.from_layers``)."""
        s, b = self.action_scale.numpy(), self.action_bias.numpy()
        if not (np.allclose(s, 0.5) and np.allclose(b, 0.5)):
            raise ValueError(f"action scale {s} and bias {b}: a flight policy maps tanh to [0, 1]")
        return [
            (m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
            for m in (self.fc1, self.fc2, self.fc_mean)
        ]


def sac(
    env_id: str,
    env_kwargs: dict,
    *,
    seed: int = 1,
    total_timesteps: int = 1_000_000,
    buffer_size: int = 1_000_000,
    gamma: float = 0.99,
    tau: float = 0.005,
    batch_size: int = 256,
    learning_starts: int = 5_000,
    policy_lr: float = 3e-4,
    q_lr: float = 1e-3,
    policy_frequency: int = 2,
    target_network_frequency: int = 1,
    alpha: float = 0.2,
    autotune: bool = True,
    hidden: int = 256,
    snapshot_every: int = 0,
    torch_deterministic: bool = True,
    reward_scale: float = 1.0,
    failure_reward: float = 0.0,
):
    """Trains CleanRL's SAC on ``env_id`` (the defaults are the script's); returns
    ``(actor, snapshots, seconds)``: the final actor, ``[(step, mean_layers), ...]`` every
    ``snapshot_every`` steps and at the end, and the training's wall-clock time. The agent
    learns ``reward_scale`` times the env's reward (at the satellite level the env's reward sums
    the control periods of a decision; our trainer learns their mean)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.backends.cudnn.deterministic = torch_deterministic
    device = torch.device("cpu")

    envs = gym.make_vec(
        env_id,
        num_envs=1,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **env_kwargs,
    )
    assert isinstance(envs.single_action_space, gym.spaces.Box), "only continuous action space is supported"
    # The warm-up actions are drawn from the action space: seeded, as CleanRL's own sac_continuous_action.py
    # does, so a run repeats bit for bit.
    envs.single_action_space.seed(seed)
    obs_dim = int(np.prod(envs.single_observation_space.shape))
    act_dim = int(np.prod(envs.single_action_space.shape))
    low, high = envs.single_action_space.low, envs.single_action_space.high

    actor = Actor(obs_dim, act_dim, hidden, low, high).to(device)
    qf1 = SoftQNetwork(obs_dim, act_dim, hidden).to(device)
    qf2 = SoftQNetwork(obs_dim, act_dim, hidden).to(device)
    qf1_target = SoftQNetwork(obs_dim, act_dim, hidden).to(device)
    qf2_target = SoftQNetwork(obs_dim, act_dim, hidden).to(device)
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    q_optimizer = optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=q_lr)
    actor_optimizer = optim.Adam(list(actor.parameters()), lr=policy_lr)

    # Automatic entropy tuning
    if autotune:
        target_entropy = -torch.prod(torch.Tensor(envs.single_action_space.shape).to(device)).item()
        log_alpha = torch.zeros(1, requires_grad=True, device=device)
        alpha = log_alpha.exp().item()
        a_optimizer = optim.Adam([log_alpha], lr=q_lr)

    rb = ReplayBuffer(
        buffer_size,
        envs.single_observation_space,
        envs.single_action_space,
        device,
        handle_timeout_termination=False,
    )
    snapshots = []
    start_time = time.perf_counter()

    obs, _ = envs.reset(seed=seed)
    obs = obs.copy()
    for global_step in range(total_timesteps):
        if global_step < learning_starts:
            actions = np.array([envs.single_action_space.sample() for _ in range(envs.num_envs)])
        else:
            actions, _, _ = actor.get_action(torch.Tensor(obs).to(device))
            actions = actions.detach().cpu().numpy()

        next_obs, rewards, terminations, truncations, infos = envs.step(actions)
        real_next_obs = next_obs.copy()
        for idx, trunc in enumerate(truncations):
            if trunc:
                real_next_obs[idx] = infos["final_obs"][idx]
        if reward_scale != 1.0:
            rewards = rewards * reward_scale
        if failure_reward:
            rewards = rewards + failure_reward * terminations
        rb.add(obs, real_next_obs, actions, rewards, terminations, [{}])
        obs = next_obs.copy()

        if global_step > learning_starts:
            data = rb.sample(batch_size)
            with torch.no_grad():
                next_state_actions, next_state_log_pi, _ = actor.get_action(data.next_observations)
                qf1_next_target = qf1_target(data.next_observations, next_state_actions)
                qf2_next_target = qf2_target(data.next_observations, next_state_actions)
                min_qf_next_target = torch.min(qf1_next_target, qf2_next_target) - alpha * next_state_log_pi
                next_q_value = data.rewards.flatten() + (1 - data.dones.flatten()) * gamma * (min_qf_next_target).view(-1)

            qf1_a_values = qf1(data.observations, data.actions).view(-1)
            qf2_a_values = qf2(data.observations, data.actions).view(-1)
            qf1_loss = F.mse_loss(qf1_a_values, next_q_value)
            qf2_loss = F.mse_loss(qf2_a_values, next_q_value)
            qf_loss = qf1_loss + qf2_loss

            q_optimizer.zero_grad()
            qf_loss.backward()
            q_optimizer.step()

            if global_step % policy_frequency == 0:  # TD 3 Delayed update support
                for _ in range(policy_frequency):  # compensate for the delay by doing 'actor_update_interval' instead of 1
                    pi, log_pi, _ = actor.get_action(data.observations)
                    qf1_pi = qf1(data.observations, pi)
                    qf2_pi = qf2(data.observations, pi)
                    min_qf_pi = torch.min(qf1_pi, qf2_pi)
                    actor_loss = ((alpha * log_pi) - min_qf_pi).mean()

                    actor_optimizer.zero_grad()
                    actor_loss.backward()
                    actor_optimizer.step()

                    if autotune:
                        with torch.no_grad():
                            _, log_pi, _ = actor.get_action(data.observations)
                        alpha_loss = (-log_alpha.exp() * (log_pi + target_entropy)).mean()

                        a_optimizer.zero_grad()
                        alpha_loss.backward()
                        a_optimizer.step()
                        alpha = log_alpha.exp().item()

            # update the target networks
            if global_step % target_network_frequency == 0:
                for param, target_param in zip(qf1.parameters(), qf1_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
                for param, target_param in zip(qf2.parameters(), qf2_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)

        if snapshot_every and (global_step + 1) % snapshot_every == 0:
            snapshots.append((global_step + 1, actor.mean_layers()))

    seconds = time.perf_counter() - start_time
    if not snapshots or snapshots[-1][0] != total_timesteps:
        snapshots.append((total_timesteps, actor.mean_layers()))
    envs.close()
    return actor, snapshots, seconds
