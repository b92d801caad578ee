"""The anchor for `learner bench`: throng's default DQN, DDPG and TD3 updates in PyTorch.

Not part of the project (nothing imports it, CI does not run it); it exists so that the
learner's update time can be compared with PyTorch's on the same machine, same networks, same
batch and the same thread count. Run it from a throwaway virtualenv:

    python3 -m venv /tmp/torchenv && /tmp/torchenv/bin/pip install torch
    /tmp/torchenv/bin/python learner/reference/pytorch_update.py --threads 2 --updates 50

and `target/release/learner bench --updates 50` right after (BENCHMARKS.md, Learner).

What it mirrors (deploy/configs/default.toml and learner/src/{dqn,ddpg,td3}.rs):
- the trunk: 3 stacked scans of 360 beams, conv 16 (k 5, s 2) and 32 (k 3, s 2), ReLU,
  flattened (2816) and joined by the 8 goal/velocity inputs (and, for a critic, the action);
  one dense layer of 128, ReLU; DQN 17 outputs (365,617 parameters), mu 2 (tanh, projected
  onto the unit disc), Q 1;
- batch 64; Adam (eps 1e-8), gradients clipped by their global norm (10);
- DQN: double-DQN target with n-step discounts, importance-weighted Huber loss (delta 10),
  hard target update every 500 updates, |y - Q| returned as priorities;
- DDPG: target R + g Q'(s', mu'(s')), importance-weighted squared error, actor loss
  -mean Q(s, mu(s)) with the critic's own gradients off, soft updates (tau 0.005);
- TD3: twin critics and the minimum of their targets, smoothing noise 0.2 clipped to 0.5,
  the actor and the targets every second update.
Every update ends by reading the loss, the mean Q and the priorities back to the host, as
the learner does.
"""

import argparse
import statistics
import time

import torch
from torch import nn

BEAMS, FRAMES, STATE, ACTIONS, ACTION_DIM, BATCH = 360, 3, 8, 17, 2, 64


class Trunk(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv1d(FRAMES, 16, 5, stride=2), nn.ReLU(),
            nn.Conv1d(16, 32, 3, stride=2), nn.ReLU(), nn.Flatten())
        self.features = 32 * 88

    def forward(self, scans):
        return self.conv(scans)


class Head(nn.Module):
    """Trunk, then [features, state, extra] -> 128 -> outputs."""

    def __init__(self, extra, outputs):
        super().__init__()
        self.trunk = Trunk()
        self.dense = nn.Linear(self.trunk.features + STATE + extra, 128)
        self.out = nn.Linear(128, outputs)

    def forward(self, scans, state, *extra):
        x = torch.cat([self.trunk(scans), state, *extra], 1)
        return self.out(torch.relu(self.dense(x)))


def project(a):
    a = a.clamp(-1.0, 1.0)
    norm = (a.square().sum(1, keepdim=True) + 1e-12).sqrt()
    return a / norm.clamp_min(1.0)


class Policy(Head):
    def __init__(self):
        super().__init__(0, ACTION_DIM)

    def forward(self, scans, state):
        return project(torch.tanh(super().forward(scans, state)))


def batch(g):
    def obs():
        return (torch.rand(BATCH, FRAMES, BEAMS, generator=g) * 10.0,
                torch.rand(BATCH, STATE, generator=g) * 2 - 1)
    (s, x), (s2, x2) = obs(), obs()
    return dict(
        scans=s, state=x, next_scans=s2, next_state=x2,
        action_index=torch.randint(0, ACTIONS, (BATCH, 1), generator=g),
        action=torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1,
        reward=torch.rand(BATCH, 1, generator=g) * 2 - 1,
        discount=torch.where(torch.rand(BATCH, 1, generator=g) < 0.05, 0.0, 0.97),
        weight=torch.rand(BATCH, 1, generator=g) * 0.8 + 0.2)


def step(optimizer, params, loss):
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = nn.utils.clip_grad_norm_(params, 10.0)
    optimizer.step()
    return norm


def report(loss, q, td, norm):
    return loss.item(), q.mean().item(), td.abs().flatten().tolist(), norm.item()


class Dqn:
    def __init__(self):
        self.online, self.target = Head(0, ACTIONS), Head(0, ACTIONS)
        self.target.load_state_dict(self.online.state_dict())
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=1e-4, eps=1e-8)
        self.updates = 0

    def update(self, b):
        with torch.no_grad():
            best = self.online(b["next_scans"], b["next_state"]).argmax(1, keepdim=True)
            next_q = self.target(b["next_scans"], b["next_state"]).gather(1, best)
            y = b["reward"] + b["discount"] * next_q
        q = self.online(b["scans"], b["state"]).gather(1, b["action_index"])
        td = y - q
        loss = (nn.functional.huber_loss(q, y, reduction="none", delta=10.0) * b["weight"]).mean()
        norm = step(self.optimizer, self.online.parameters(), loss)
        self.updates += 1
        if self.updates % 500 == 0:
            self.target.load_state_dict(self.online.state_dict())
        return report(loss, q, td, norm)


def soft_update(target, online, tau=0.005):
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


def adam(net):
    return torch.optim.Adam(net.parameters(), lr=3e-4, eps=1e-8)


def copy(net, like):
    net.load_state_dict(like.state_dict())
    return net


class Ddpg:
    def __init__(self, twins=1, delay=1, smoothing=False):
        self.actor, self.actor_target = Policy(), Policy()
        copy(self.actor_target, self.actor)
        self.critics = [Head(ACTION_DIM, 1) for _ in range(twins)]
        self.targets = [copy(Head(ACTION_DIM, 1), c) for c in self.critics]
        self.actor_opt = adam(self.actor)
        self.critic_opts = [adam(c) for c in self.critics]
        self.delay, self.smoothing, self.updates = delay, smoothing, 0

    def update(self, b):
        with torch.no_grad():
            a2 = self.actor_target(b["next_scans"], b["next_state"])
            if self.smoothing:
                a2 = project(a2 + (torch.randn_like(a2) * 0.2).clamp(-0.5, 0.5))
            next_q = torch.stack([t(b["next_scans"], b["next_state"], a2)
                                  for t in self.targets]).min(0).values
            y = b["reward"] + b["discount"] * next_q
        out = None
        for critic, opt in zip(self.critics, self.critic_opts):
            q = critic(b["scans"], b["state"], b["action"])
            td = y - q
            loss = (td.square() * b["weight"]).mean()
            norm = step(opt, critic.parameters(), loss)
            out = out or (loss, q, td, norm)
        self.updates += 1
        if self.updates % self.delay == 0:
            critic = self.critics[0]
            critic.requires_grad_(False)
            loss = -critic(b["scans"], b["state"], self.actor(b["scans"], b["state"])).mean()
            step(self.actor_opt, self.actor.parameters(), loss)
            critic.requires_grad_(True)
            soft_update(self.actor_target, self.actor)
            for t, c in zip(self.targets, self.critics):
                soft_update(t, c)
        return report(*out)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--updates", type=int, default=50)
    p.add_argument("--algorithm", default="all", choices=["dqn", "ddpg", "td3", "all"])
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    b = batch(torch.Generator().manual_seed(2))
    agents = dict(dqn=Dqn, ddpg=Ddpg, td3=lambda: Ddpg(twins=2, delay=2, smoothing=True))
    for name in agents if args.algorithm == "all" else [args.algorithm]:
        agent = agents[name]()
        for _ in range(args.updates // 5 + 3):
            agent.update(b)
        times = []
        for _ in range(args.updates):
            t = time.perf_counter()
            agent.update(b)
            times.append((time.perf_counter() - t) * 1e3)
        times.sort()
        params = sum(p.numel() for p in (agent.online if name == "dqn" else agent.actor).parameters())
        print(f"pytorch {torch.__version__} {name}: {statistics.median(times):.2f} ms median per "
              f"update ({statistics.mean(times):.2f} mean, {times[len(times) * 9 // 10]:.2f} p90) "
              f"over {args.updates} updates; batch {BATCH}, {params} parameters, "
              f"{args.threads} threads")


if __name__ == "__main__":
    main()
