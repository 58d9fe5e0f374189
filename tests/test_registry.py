"""The registries (entry points) through which the core finds its clients: every name resolves."""

from __future__ import annotations

import argparse

import pytest

from dijit_gym import registry
from dijit_gym.envs import backends
from dijit_gym.evaluation.policies import make_policy, policy_names
from dijit_gym.tasks import TaskSpec, get_task, task_names


@pytest.mark.parametrize("group", registry.GROUPS)
def test_every_registered_name_resolves(group):
    eps = registry.registered(group)
    assert eps, f"nothing registered in {group}: reinstall the package metadata (pip install -e .)"
    for ep in eps.values():
        obj = registry.load(ep, group)
        if group == registry.BACKENDS:
            assert isinstance(obj, backends.Backend), ep.name
        elif group == registry.TASKS:
            assert isinstance(obj, TaskSpec) and obj.name == ep.name, ep.name
        else:
            assert callable(obj), ep.name


def test_the_project_registers_its_policies_commands_and_backends():
    assert policy_names() == (
        "homography",
        "homography-pursuit",
        "homography-search",
        "homography-stabilize",
        "naive",
        "random",
        "ppo:PATH",
        "rllib:PATH",
    )
    assert backends.backend_names() == ("hardware", "mujoco")
    commands = set(registry.names(registry.COMMANDS))
    assert commands == {
        "bench",
        "board",
        "calibrate",
        "demo",
        "emulator",
        "evaluate",
        "identify",
        "record",
        "render",
        "train",
    }
    assert task_names() == ("fixation", "none", "pursuit", "search", "stabilize")


def test_each_task_names_a_registered_baseline_policy_and_metrics_it_computes():
    for name in task_names():
        task = get_task(name).task
        if task.baseline_policy is not None:
            registry.find(registry.POLICIES, task.baseline_policy, "policy")
        names = [m.name for m in task.metrics]
        assert len(set(names)) == len(names) and (task.main_metric in names or not names), name


def test_each_command_entry_point_adds_the_subcommand_it_is_named_after():
    for name, ep in registry.registered(registry.COMMANDS).items():
        sub = argparse.ArgumentParser().add_subparsers()
        ep.load()(sub)
        assert list(sub.choices) == [name]


@pytest.mark.parametrize(
    "group,spec,what",
    [
        (registry.POLICIES, "pid", "policy"),
        (registry.POLICIES, "homography:x", "policy"),
        (registry.POLICIES, "ppo", "policy"),
        (registry.BACKENDS, "gazebo", "backend"),
        (registry.TASKS, "saccade", "task"),
        (registry.COMMANDS, "", "command"),
    ],
)
def test_unknown_names_get_one_line_listing_the_registered_ones(group, spec, what):
    with pytest.raises(ValueError) as info:
        registry.find(group, spec, what)
    message = str(info.value)
    assert "\n" not in message and f"unknown {what} {spec!r}" in message
    assert message.endswith(", ".join(registry.names(group)))


def test_a_policy_argument_reaches_its_factory():
    with pytest.raises(ValueError, match="needs the path of a trained agent"):
        make_policy("ppo:", env=None)
    with pytest.raises(ValueError, match="no trained agent at /nonexistent/agent.zip"):
        make_policy("ppo:/nonexistent/agent.zip", env=None)


def test_an_entry_point_whose_module_is_missing_names_it_and_its_extra():
    from importlib.metadata import EntryPoint

    ep = EntryPoint(name="ppo:PATH", value="no_such_package.policy:factory [rl]", group=registry.POLICIES)
    with pytest.raises(ImportError, match=r"no_such_package.policy:factory.*pip install -e '\.\[rl\]'"):
        registry.load(ep, "policy")


def test_an_empty_registry_says_to_reinstall(monkeypatch):
    monkeypatch.setattr(registry, "entry_points", lambda group: [])
    with pytest.raises(ValueError, match=r"no backend is registered .*pip install -e \."):
        registry.find(registry.BACKENDS, "mujoco", "backend")
