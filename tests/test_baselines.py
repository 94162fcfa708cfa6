"""The paper's comparison systems (Table II): what makes each that system. Mod-IIN matches the robot's frames
with plain SIFT (no affine simulation, no colour gate); IEVE approaches an ambiguous candidate and matches it
again before it accepts it; GaussNav explores before it recognises anything, and those steps count."""

from __future__ import annotations

import numpy as np
import pytest

from agent_scenes import oracle_agent, small_sim
from splatsearch.agent import AgentConfig, SplatSearchAgent
from splatsearch.agents import load_agent_config
from splatsearch.runner import RunConfig, run_episode
from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

PAPER_SYSTEMS = ("mod_iin", "ieve", "gaussnav")


@pytest.fixture(scope="module")
def home():
    sim = small_sim(max_steps=200)
    eps = EpisodeGenerator(sim, EpisodeConfig(min_geodesic_m=1.5), "val", np.random.default_rng(0)).generate(3)
    yield sim, next(e for e in eps if e.object_category == "chair")
    sim.close()


@pytest.mark.parametrize("name", PAPER_SYSTEMS)
def test_the_paper_systems_match_with_plain_sift(name):
    """No affine simulation of the goal image, no colour gate, no VCICN: those are SplatSearch's (ours)."""
    cfg = load_agent_config(name)
    assert cfg.backends.matcher == "sift" and not cfg.backends.sift_affine_goal
    assert cfg.fem.appearance_min == 0.0 and not cfg.fem.appearance_view0 and not cfg.use_vcicn
    assert cfg.effective_weights().beta == 0.0 and cfg.effective_weights().delta == 0.0  # nearest frontier


def test_mod_iin_scores_frames_with_plain_sift_features(home):
    """Mod-IIN's goal features are plain SIFT's keypoints (the splatsearch preset's ASIFT finds many more), it
    builds no colour histogram to gate with, and it re-identifies the goal in its own frames."""
    sim, ep = home
    goal_obs = sim.goal_observation(ep)
    mod = oracle_agent(load_agent_config("mod_iin@oracle"), sim)
    ours = oracle_agent(load_agent_config("splatsearch@oracle", ["use_vcicn=false"]), sim)
    for agent in (mod, ours):
        agent.reset(goal_obs.rgb, None, goal_obs)
    plain = mod.backends.matcher.features(goal_obs.rgb)
    assert len(mod.goal_features[0]) == len(plain[0])
    assert len(ours.goal_features[0]) > 2 * len(plain[0])
    assert mod.goal_appearance is None and ours.goal_appearance is not None
    assert mod.cfg.recognition == "frame" and mod.gmap is None


def test_ieve_approaches_an_ambiguous_candidate_before_accepting_it(home, monkeypatch):
    """A candidate scored between approach_min and tau_m is not a match: the robot goes to within
    verify_distance of it, faces it, and only a match there is accepted."""
    import splatsearch.agent as agent_module

    sim, ep = home
    far = {"s": 8}

    def fake_score(goal, images, matcher, cfg, masks, feats, appearance):  # 8 from afar, 20 once close
        from splatsearch.fem import ObjectScore

        s = far["s"]
        return ObjectScore(s, 0, [s], s >= cfg.tau_m)

    monkeypatch.setattr(agent_module, "object_score", fake_score)
    cfg = load_agent_config("ieve@oracle")
    agent = oracle_agent(cfg, sim)
    close_enough = []

    def on_sighting(entry, mask, obs):
        d = np.linalg.norm(obs.pose_c2w[[0, 2], 3] - entry.centroid[[0, 2]])
        close_enough.append(d)
        far["s"] = 20 if entry.index in agent.ambiguous and d <= cfg.verify_distance + 0.3 else 8

    agent.on_sighting.append(on_sighting)
    run_episode(sim, agent, ep, RunConfig(sim.cfg))
    first_ambiguous = next(i for i, r in enumerate(agent.recognitions) if r.s_max == 8)
    match = next(i for i, r in enumerate(agent.recognitions) if r.match)
    assert first_ambiguous < match, "the first sighting is ambiguous and not accepted"
    assert agent.matched is not None and agent.recognitions[match].entry in agent.ambiguous | agent.approached


def test_ieve_without_approach_accepts_only_above_tau_m(home, monkeypatch):
    """approach_min = 0 turns the approach off: ambiguous scores are never followed up."""
    import splatsearch.agent as agent_module
    from splatsearch.fem import ObjectScore

    sim, ep = home
    monkeypatch.setattr(agent_module, "object_score", lambda *a, **k: ObjectScore(8, 0, [8], False))
    agent = oracle_agent(load_agent_config("ieve@oracle", ["approach_min=0"]), sim)
    run_episode(sim, agent, ep, RunConfig(sim.cfg))
    assert not agent.ambiguous and not agent.approached and agent.matched is None


def test_gaussnav_explores_first_and_those_steps_count(home, monkeypatch):
    """No FEM decision before the home is explored (or its exploration budget spent); then every goal-class
    instance of D_O is scored through map renders at that step, the best is gone to, and the episode's steps
    include the exploration. FEM is replaced by a score that grows with each call, so the last instance scored
    is the best."""
    import splatsearch.agent as agent_module
    from splatsearch.fem import ObjectScore

    sim, ep = home
    calls = []

    def growing(goal, images, matcher, cfg, masks, feats, appearance):
        calls.append(len(images))
        return ObjectScore(7 + len(calls), 0, [7 + len(calls)], True)

    monkeypatch.setattr(agent_module, "object_score", growing)
    agent = oracle_agent(load_agent_config("gaussnav@oracle", ["nvsm.image_size=96"]), sim)
    r = run_episode(sim, agent, ep, RunConfig(sim.cfg))
    assert agent.explored_at is not None and agent.explored_at > agent.initial_turns
    assert agent.recognitions and all(rec.step == agent.explored_at for rec in agent.recognitions)
    assert {rec.source for rec in agent.recognitions} == {"nvsm"} and set(calls) == {agent.cfg.nvsm.n_views}
    assert len({rec.entry for rec in agent.recognitions}) == len(agent.db.entries) >= 2  # every instance
    assert agent.matched.index == agent.recognitions[-1].entry  # the best, not the first match
    assert agent.stop_reason == "matched" and r["steps"] >= agent.explored_at  # its exploration counts


def test_gaussnav_localises_when_its_exploration_budget_is_spent(home):
    sim, ep = home
    agent = oracle_agent(load_agent_config("gaussnav@oracle", ["nvsm.image_size=96", "explore_max_steps=40"]), sim)
    run_episode(sim, agent, ep, RunConfig(sim.cfg))
    assert agent.explored_at == 40


def test_explore_first_needs_the_map_and_nvsm():
    with pytest.raises(ValueError, match="explore_first"):
        SplatSearchAgent(AgentConfig(explore_first=True, recognition="frame"))
