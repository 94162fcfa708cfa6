# The bench protocol (issue 24): which homes and episodes each use of the bench may see. Versioned and
# frozen: `splatsearch episodes protocol --out DIR` writes every set's episodes (copied from `episodes:`,
# the files themselves) and checks them against the sha256 below (a hash of the loaded episodes,
# splatsearch.sim.episodes.episodes_sha256), and `navigate bench --protocol SET` refuses episodes that
# differ. Changing a set means a new version.
#
# Version 2 (2026-12-23) ships the episode files. Version 1 pinned only their hashes and regenerated them
# on each machine; on a new machine (AMD EPYC, Mesa 22.3.6 llvmpipe) the same code generated other
# episodes for every split (the same homes, starts, goal objects and geodesic distances, but not the same
# bytes), so version 1's episodes could not be written again. The homes, counts and seeds are version 1's;
# the files are those this machine generated (`episodes protocol --regenerate` compares a machine's own).
#
# The rule: every choice (a threshold, a preset value, a recipe, a variant) is made on `tune`.
# `test` only reports: a run on test never selects anything, and nothing is rerun on test to change it.
version: 2
episodes: episodes_v2  # beside this file: <set>/<split>/content/*.json.gz
sets:
  tune:
    purpose: every choice is made here (thresholds, presets, recipes, variants)
    # val homes 0:50, two val_hard and one val episode per home. It holds today's bench homes 0:25 and
    # the recognition lab's 25:45. In version 1, val_hard with seed 1 on homes 0:25 was the old bench's set B.
    val_hard: {scenes: "0:50", per_scene: 2, seed: 1, sha256: 0581880456d232a78ae655caebf15550ca5772e3ac19de65e7618ac89694c6f4}
    val: {scenes: "0:50", per_scene: 1, seed: 0, sha256: 54dfac4a9bb6aed82c2fbc3d01a71eb16218a425602ed64f684310663c4b8e0e}
  test:
    purpose: reporting only; never used for any choice
    # val homes 100:300, one episode per home, so that episodes are nearly independent
    val_hard: {scenes: "100:300", per_scene: 1, seed: 2, sha256: 8b2d067205558eb08c9d4e25acf18471a133e84f2035730b49a702370042fbe8}
    val: {scenes: "100:200", per_scene: 1, seed: 2, sha256: cef0f54d17a041530cf3b3e2913fbc21c97ca3827bc93c4a18627b5089a7bd60}
# The settings every table of the bench runs at: a navigate preset and agent overrides for every agent.
# Chosen on tune by issue 26 (docs/resolution.md): the robot at 320x240 (cpu_bench; frontier_greedy's val_hard
# SR 0.69 at 160x120 -> 0.88), NVSM kept at 128 px (256 px added nothing on hybrid views in the lab, val homes
# 25:35). VCICN waits for its completions (ours: the paper runs it beside the main loop), so that a rerun
# repeats the rows.
bench:
  config: cpu_bench
  agent_set: [nvsm.image_size=128, vcicn.asynchronous=false]
# The paper's tables: the agents of each (navigate bench --table), the agent every other is paired
# against, and the set it reports on by default.
tables:
  II:
    set: test
    baseline: frontier_greedy
    agents: [frontier_greedy, no_nvsm, no_vcicn, splatsearch, oracle]
  III:
    set: tune
    baseline: splatsearch
    agents: [splatsearch, no_nvsm, no_vcicn, no_scs, no_vcs, n_r4, n_r12, r_v0.5, r_v2]
