# Bench protocol version 3, superseded by version 4 (protocol.yaml beside this file) and kept so that its
# cells (results/bench/table2, table3) are still read against their own episodes. The bench protocol: which homes and episodes each use of the bench may see. Versioned and
# frozen: `splatsearch episodes protocol --out DIR` writes every set's episodes (copied from `episodes:`,
# the files themselves) and checks them against the sha256 below (a hash of the loaded episodes,
# splatsearch.sim.episodes.episodes_sha256), and `navigate bench --protocol SET` refuses episodes that
# differ. Changing a set means a new version.
#
# Version 3 (2026-12-24) ships version 1's episodes. Version 1 pinned only their hashes and regenerated them
# on each machine; one machine (AMD EPYC family 25, 2026-12-23) generated other bytes from the same code (the
# goal cameras' quaternions and the goals' radii differ in their last binary digit), so version 2 shipped
# that machine's files. The next machine (AMD EPYC family 26) generated version 1's four hashes exactly, so
# version 3 ships those files, and version 1's cells (results/bench/table2) can be finished on any machine. The homes, counts,
# seeds and hashes are version 1's (`episodes protocol --regenerate` compares a machine's own; docs/bench.md,
# "Protocol versions").
#
# The rule: every choice (a threshold, a preset value, a recipe, a variant) is made on `tune`.
# `test` only reports: a run on test never selects anything, and nothing is rerun on test to change it.
version: 3
episodes: episodes_v3  # beside this file: <set>/<split>/content/*.json.gz
sets:
  tune:
    purpose: every choice is made here (thresholds, presets, recipes, variants)
    # val homes 0:50, two val_hard and one val episode per home. It holds today's bench homes 0:25 and
    # the recognition lab's 25:45. val_hard with seed 1 on homes 0:25 is the old bench's set B exactly.
    val_hard: {scenes: "0:50", per_scene: 2, seed: 1, sha256: 0d8e11e67bfe7ce53d16e1f4402141afd1903c9fdf61b39deda514209c26c94a}
    val: {scenes: "0:50", per_scene: 1, seed: 0, sha256: 9115985bd56b04230a00244b9b440c930f103528929fe34047a6562f9a53c9c0}
  test:
    purpose: reporting only; never used for any choice
    # val homes 100:300, one episode per home, so that episodes are nearly independent
    val_hard: {scenes: "100:300", per_scene: 1, seed: 2, sha256: a995103b4d23ed08a9ed24d03265ec3a0b327df22a9f37291fd090d5a43b5d53}
    val: {scenes: "100:200", per_scene: 1, seed: 2, sha256: b026d4e649965e0c481a217160fd07820006df1ff6e9ee969fad855f64bc0da8}
# The settings every table of the bench runs at: a navigate preset and agent overrides for every agent.
# Chosen on tune (docs/history/resolution.md): the robot at 320x240 (cpu_bench; frontier_greedy's val_hard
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
