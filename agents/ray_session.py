"""Ray for a training run: a one-machine Ray bound to 127.0.0.1, or an existing cluster joined.

A Ray cluster runs whatever any client that reaches its ports sends it (docs/scaling.md), so the
Ray this project starts listens on loopback only: Ray's "local only" mode
(`RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`, set before Ray is imported) makes the node's address
127.0.0.1, which every Ray server then binds to; the address is checked after the start and Ray
is stopped if it is anything else. The dashboard stays off unless asked for, and then listens on
127.0.0.1 too. Joining a cluster (`address`) takes that cluster's own network settings.

The resources a run asks for are checked against this machine (`check_local_resources`) before
Ray starts, and against the cluster (`check_cluster_resources`) once joined, so a run that could
never be placed fails at once instead of waiting for CPUs that never come.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
from collections.abc import Iterator

from agents.config import RLlibParams

LOOPBACK = "127.0.0.1"
LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray's nodes take the loopback address


def needed_resources(r: RLlibParams) -> dict[str, float]:
    """CPUs and GPUs the run's Ray actors reserve (the driver's own sampling and learning excluded)."""
    learner_cpus = r.num_learners if r.num_gpus_per_learner == 0 else 0
    return {
        "CPU": r.num_env_runners * r.num_cpus_per_env_runner + learner_cpus,
        "GPU": max(1, r.num_learners) * r.num_gpus_per_learner,
    }


def _gpu_count() -> int:
    import torch

    return torch.cuda.device_count() if torch.cuda.is_available() else 0


def check_local_resources(r: RLlibParams) -> None:
    """ValueError when this machine cannot hold the run's actors (checked before Ray starts)."""
    need, cpus = needed_resources(r), os.cpu_count() or 1
    if need["CPU"] > cpus:
        raise ValueError(
            f"{r.num_env_runners} env runner(s) x {r.num_cpus_per_env_runner} CPU and {r.num_learners} learner(s) "
            f"need {need['CPU']:g} CPUs, this machine has {cpus}: use fewer runners, --num-cpus-per-env-runner "
            "below 1, or --address to run on a cluster"
        )
    if need["GPU"] > 0 and math.ceil(need["GPU"]) > _gpu_count():
        raise ValueError(
            f"--num-gpus-per-learner {r.num_gpus_per_learner:g} needs {need['GPU']:g} GPU(s), "
            f"this machine has {_gpu_count()}"
        )


def check_cluster_resources(r: RLlibParams) -> None:
    """ValueError when the joined cluster has fewer CPUs or GPUs in all than the run reserves."""
    import ray

    have = ray.cluster_resources()
    for kind, amount in needed_resources(r).items():
        if amount > have.get(kind, 0):
            raise ValueError(f"the run needs {amount:g} {kind}s, the Ray cluster has {have.get(kind, 0):g}")


def node_address() -> str:
    import ray

    return ray.util.get_node_ip_address()


@contextlib.contextmanager
def ray_session(address: str | None = None, *, dashboard: bool = False, num_cpus: int | None = None) -> Iterator[str]:
    """Ray for the block: joined at `address`, or started on loopback and stopped afterwards.

    A Ray already initialised in this process (a test's cluster) is used as it is and left
    running. Yields the address of this process's node.
    """
    if address is None:
        os.environ.setdefault(LOCAL_ONLY_ENV, "0")
    import ray

    if ray.is_initialized():
        yield node_address()
        return
    common = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is not None:
        ray.init(address=address, **common)
    else:
        ray.init(
            num_cpus=num_cpus or os.cpu_count(),
            include_dashboard=dashboard,
            dashboard_host=LOOPBACK,
            **common,
        )
    try:
        here = node_address()
        if address is None and here != LOOPBACK:
            raise RuntimeError(
                f"Ray started on {here}, not {LOOPBACK} ({LOCAL_ONLY_ENV} must be 0 when Ray is first imported): "
                "stopped it rather than listen on the network"
            )
        yield here
    finally:
        ray.shutdown()
