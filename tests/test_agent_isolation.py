"""Ground-truth isolation: a whole episode to STOP with NVSM and an asynchronous tiny VCICN, where the
simulator's ground truth raises when anything but the oracle backends asks for it or reads it, takes the
same actions as the run where ground truth is plain. (The agent's Observation has no ground truth field
at all; this checks the one channel there is.)"""

from __future__ import annotations

import sys
import threading

import numpy as np
import pytest

from agent_scenes import small_sim
from splatsearch.agent import AgentConfig, SplatSearchAgent
from splatsearch.perception import make_backends
from splatsearch.perception.config import BackendsConfig
from splatsearch.runner import RunConfig, run_episode
from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator
from splatsearch.vcicn.build import build_components
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.pipeline import VCICNPipeline

ORACLE = "splatsearch.perception.oracle"


class GroundTruthLeak(BaseException):
    """BaseException, so that no ``except Exception`` fallback in the agent can swallow it."""


class OracleOnly:
    """Wraps a GroundTruth: any attribute read from outside the oracle backends raises."""

    def __init__(self, gt):
        object.__setattr__(self, "_gt", gt)

    def __getattribute__(self, name):
        reader = sys._getframe(1).f_globals.get("__name__")
        if reader != ORACLE:
            raise GroundTruthLeak(f"{reader} read GroundTruth.{name}")
        return getattr(object.__getattribute__(self, "_gt"), name)


class SteppedPipeline:
    """The VCICN pipeline in the agent's worker thread, held until the simulator steps: a call made
    during step k is never done when step k ends and always done when step k + 1 begins, so an
    asynchronous run is reproducible."""

    def __init__(self, pipe):
        self.pipe, self.calls, self.busy = pipe, 0, 0
        self.go, self.idle = threading.Event(), threading.Condition()

    def __call__(self, *args, **kw):
        with self.idle:
            self.busy += 1
        self.go.wait()
        try:
            return self.pipe(*args, **kw)
        finally:
            with self.idle:
                self.busy, self.calls = self.busy - 1, self.calls + 1
                self.idle.notify_all()

    def drain(self):
        self.go.set()
        with self.idle:
            self.idle.wait_for(lambda: self.busy == 0)
        self.go.clear()


class Recorder:
    """The simulator as run_episode sees it; records actions, lets VCICN finish between steps and,
    with ``guard``, gives ground truth only to the oracle backends, which alone may read it."""

    def __init__(self, sim, pipeline, guard):
        self.sim, self.pipeline, self.guard, self.actions = sim, pipeline, guard, []

    def __getattr__(self, name):
        return getattr(self.sim, name)

    def ground_truth(self, obs):
        if not self.guard:
            return self.sim.ground_truth(obs)
        caller = sys._getframe(1).f_globals.get("__name__")
        if caller != ORACLE:
            raise GroundTruthLeak(f"{caller} asked for ground truth")
        return OracleOnly(self.sim.ground_truth(obs))

    def reset(self, episode):
        self.actions = []
        return self.sim.reset(episode)

    def step(self, action):
        self.actions.append(int(action))
        self.pipeline.drain()
        return self.sim.step(action)


@pytest.fixture(scope="module")
def home():
    sim = small_sim(max_steps=150)
    yield sim, EpisodeGenerator(sim, EpisodeConfig(min_geodesic_m=1.5), "val", np.random.default_rng(0)).generate(3)
    sim.close()


def _config(recognition: str) -> AgentConfig:
    oracle = BackendsConfig(detector="oracle", segmenter="oracle")
    if recognition == "frame":  # FEM on the robot's frames: it matches the chair and walks to it
        cfg = AgentConfig(recognition="frame", use_gaussian_map=False, backends=oracle)
        cfg.fem.tau_m = 12
        return cfg
    cfg = AgentConfig(backends=oracle)  # NVSM on the 3DGS map, VCICN in its worker thread
    cfg.gaussians.iterations, cfg.nvsm.image_size = 1, 32
    cfg.vcicn.num_inference_steps, cfg.vcicn.asynchronous = 2, True
    return cfg


@pytest.mark.parametrize("recognition, index, stop_reason", [("nvsm", 0, "frontiers unreachable"),
                                                           pytest.param("frame", 1, "matched", marks=pytest.mark.slow)])
def test_an_episode_takes_the_same_actions_when_only_the_oracle_may_read_ground_truth(home, recognition, index,
                                                                                      stop_reason):
    """The NVSM run ends by STOP once every frontier left is out of the planner's reach (FEM scores 0 on
    32 px views of the tiny map); the frame run ends by STOP at the matched chair, so the approach is
    covered too."""
    sim, episodes = home
    runs = {}
    for guard in (False, True):
        pipe = VCICNPipeline(**build_components(load_model_config("tiny")))
        pipe.set_progress_bar_config(disable=True)
        stepped = SteppedPipeline(pipe)
        recorder = Recorder(sim, stepped, guard)
        cfg = _config(recognition)
        agent = SplatSearchAgent(cfg, make_backends(cfg.backends, ground_truth=recorder.ground_truth), pipeline=stepped)
        try:
            out = run_episode(recorder, agent, episodes[index], RunConfig(sim.cfg))
        finally:
            agent.close()
        runs[guard] = recorder.actions, out["stop_reason"], agent.stop_reason, stepped.calls
    plain, guarded = runs[False], runs[True]
    assert plain[1:3] == ("stop", stop_reason) and (plain[3] > 0) == (recognition == "nvsm")
    assert guarded == plain


class NoGroundTruth:
    """The simulator as run_episode sees it, whose ground truth raises for every caller."""

    def __init__(self, sim):
        self.sim = sim

    def __getattr__(self, name):
        return getattr(self.sim, name)

    def ground_truth(self, obs):
        raise GroundTruthLeak(f"{sys._getframe(1).f_globals.get('__name__')} asked for ground truth")


@pytest.mark.parametrize("agent", ["splatsearch", "frontier_greedy"])
def test_the_default_agents_read_no_ground_truth(home, agent):
    """The presets as `navigate run` builds them (learned SOIM, the goal's class detected in I^g) run a whole
    episode with the ground-truth channel raising on any read; with oracle perception the same run raises."""
    from splatsearch.agents import AgentFactory

    sim, episodes = home
    fast = ["nvsm.image_size=32", "vcicn.num_inference_steps=1", "vcicn.asynchronous=false", "gaussians.iterations=1"]
    factory = AgentFactory(agent, agent_overrides=fast)
    assert factory.agent_cfg.backends.detector == "learned" and factory.agent_cfg.goal_class == "detected"
    guarded = NoGroundTruth(sim)
    agent_ = factory(guarded, episodes[0])
    seen = []
    detect = agent_.backends.detector.detect
    agent_.backends.detector.detect = lambda obs, classes=None: seen.append(detect(obs, classes)) or seen[-1]
    try:
        out = run_episode(guarded, agent_, episodes[0], RunConfig(sim.cfg, success_distance=1.0))
    finally:
        agent_.backends.detector.detect = detect
        agent_.close()
    assert out["steps"] > 0 and "error" not in out
    assert any(seen), "the learned detector found nothing in the whole episode: the test would not cover SOIM"
    with pytest.raises(GroundTruthLeak):
        oracle = AgentFactory(f"{agent}@oracle", agent_overrides=fast)(guarded, episodes[0])
        run_episode(guarded, oracle, episodes[0], RunConfig(sim.cfg))
