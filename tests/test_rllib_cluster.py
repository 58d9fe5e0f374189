"""The rllib engine on real Ray: the Ray it starts listens on loopback only, and a run on a
two-node cluster (head and worker on 127.0.0.1, started and torn down here) places its env
runners on both nodes and improves its reward. Slow: Ray takes 10-30 s to start on 2 shared cores."""

import csv
import json
import os
from pathlib import Path

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray is imported: loopback nodes

import pytest  # noqa: E402

pytest.importorskip("stable_baselines3")
ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from agents.config import rllib_config  # noqa: E402
from agents.presets import preset  # noqa: E402
from agents.train import config_with  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _listening(pids: set[int]) -> list[tuple[int, str]]:
    """(pid, local address) of every listening TCP socket the processes `pids` hold."""
    inodes: dict[str, str] = {}
    for name in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A":  # LISTEN
                inodes[fields[9]] = fields[1]
    out = []
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:[") and target[8:-1] in inodes:
                out.append((pid, _address(inodes[target[8:-1]])))
    return out


def _address(hex_address: str) -> str:
    """/proc/net/tcp's HEXIP:PORT as dotted IPv4 (IPv4-mapped IPv6 included) or the IPv6 hex."""
    ip, port = hex_address.split(":")
    if len(ip) == 32 and ip[:24] in ("0000000000000000FFFF0000", "0" * 24):
        ip = ip[24:]
    if len(ip) == 8:
        return ".".join(str(int(ip[i : i + 2], 16)) for i in (6, 4, 2, 0)) + f":{int(port, 16)}"
    return f"[{ip}]:{int(port, 16)}"


def _assert_loopback_only():
    listeners = _listening(_descendants(os.getpid()) | {os.getpid()})
    assert listeners, "found none of Ray's sockets: the check would pass vacuously"
    wide = [(pid, a) for pid, a in listeners if not a.startswith("127.")]
    assert not wide, f"Ray processes listen beyond loopback: {wide}"


def test_the_ray_this_project_starts_listens_on_loopback_only():
    from agents.ray_session import ray_session

    assert not ray.is_initialized()
    with ray_session() as address:
        assert address == "127.0.0.1"
        _assert_loopback_only()
        assert not [a for _, a in _listening(_descendants(os.getpid())) if a.endswith(":8265")]  # no dashboard
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def two_node_cluster():
    """A head and a worker node of one CPU each on 127.0.0.1, and this process connected to them."""
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=False)
    try:
        cluster.add_node(num_cpus=1, include_dashboard=False)
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes(timeout=120)
        ray.init(address=cluster.address, log_to_driver=False)
        yield cluster
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_a_two_node_run_uses_both_nodes_and_improves(two_node_cluster, tmp_path):
    from agents.rllib_train import PROGRESS_NAME, train_rllib

    _assert_loopback_only()
    config = config_with(
        preset("features"),
        total_timesteps=2048,
        checkpoint_freq=1024,
        eval_freq=1024,
        eval_trials=(6, 4),
        **{
            "ppo.n_steps": 32,
            "ppo.batch_size": 128,
            "ppo.n_epochs": 4,
            "ppo.net_arch_pi": (64, 64),
            "ppo.net_arch_vf": (64, 64),
            "ppo.lr_schedule": "constant",
            "ppo.learning_rate": 3e-3,
        },
    )
    # One CPU per runner on one-CPU nodes: Ray can only place them one per node.
    config = rllib_config(config, num_env_runners=2, envs_per_runner=4, num_cpus_per_env_runner=1.0)
    summary = train_rllib(config, tmp_path / "run", progress_bar=False, tensorboard=False)

    nodes = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
    assert len(nodes) == 2
    assert sorted(summary["env_runner_nodes"]) == sorted(nodes)
    with open(tmp_path / "run" / PROGRESS_NAME, encoding="utf-8") as f:
        returns = [float(row["episode_return_mean"]) for row in csv.DictReader(f)]
    assert len(returns) == 8
    # Returns are minus the saccades' error (deg); random-ish actions start near -22. In 8 rounds
    # PPO reliably gains more than 4 deg (seen: about 10).
    assert returns[-1] > returns[0] + 4, returns

    from agents.rllib_policy import load_rllib_policy

    policy = load_rllib_policy(tmp_path / "run")
    assert policy.summary["status"] == "done" and policy.summary["env_runner_nodes"] == summary["env_runner_nodes"]

    # In-training evaluations, as SB3's runs make them. The first ran on a fresh eval env (later ones
    # continue its head's state), with the weights checkpointed at the same step: scoring that
    # checkpoint on a fresh eval env gives the same figures.
    import torch

    from agents.callbacks import evaluate_on_protocol
    from agents.envs import make_eval_env
    from agents.rllib_policy import RLlibAgentPolicy

    curve = json.loads((tmp_path / "run" / "learning_curve.json").read_text())
    assert [row["timesteps"] for row in curve] == [1024, 2048] and summary["final_eval"] == curve[-1]
    assert all(0 < row[key] < 30 for row in curve for key in ("left_primary_deg", "right_final_deg"))
    weights = torch.load(tmp_path / "run" / "checkpoints" / "policy_1024.pt", weights_only=True)["state_dict"]
    policy.net.load_state_dict(weights)
    eval_env = make_eval_env(config, channels_first=False)
    try:
        again = evaluate_on_protocol(RLlibAgentPolicy(policy.net, config, observes_view=True), eval_env, 10)
    finally:
        eval_env.close()
    assert again == {k: v for k, v in curve[0].items() if k not in ("timesteps", "eval_s")}
