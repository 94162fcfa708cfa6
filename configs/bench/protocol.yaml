# The bench protocol: which homes and episodes each use of the bench may see. Versioned and frozen:
# `splatsearch episodes protocol --out DIR` writes every set's episodes (copied from `episodes:`, the files
# themselves) and checks them against the sha256 below (a hash of the loaded episodes,
# splatsearch.sim.episodes.episodes_sha256), and `navigate bench --protocol SET` refuses episodes that differ.
# Changing a set means a new version; version 3 (protocol_v3.yaml) stays for its cells.
#
# Version 4: val_hard is val re-sampled, as the paper builds HM3D-val-hard from HM3D-val: every val_hard
# episode has a val twin with the same id, start and goal object, and only its goal images re-sampled
# (r in [0.5, 2.5] m, azimuth in (0, pi], 1-2 m high, look-at perturbed by +-10 deg, the generator's coverage
# filters). Starts from which the robot's own actions reach no view point are refused, and the goal cameras'
# floats rounded (configs/episodes/protocol_v4.yaml, `generator:`). `--regenerate` generates them here.
#
# The rule: every choice (a threshold, a preset value, a recipe, a variant) is made on `tune`.
# `test` only reports: a run on test never selects anything, and nothing is rerun on test to change it.
version: 4
episodes: episodes_v4  # beside this file: <set>/<split>/content/*.json.gz
generator: protocol_v4
sets:
  tune:
    purpose: every choice is made here (thresholds, presets, recipes, variants)
    # val homes 0:50, two episodes per home in each split (twins)
    val: {scenes: "0:50", per_scene: 2, seed: 4, sha256: 1b00c26f38ff153b397237ff938bc24ee717ab0cd95cdb3261d25504003d3fee}
    val_hard: {twin_of: val, episodes: 100, sha256: e95e85d00c78ddd4a7b32a506d490c5a98ca29aa65ba4fcaa96aba923253f52e}
  test:
    purpose: reporting only; never used for any choice
    # val homes 100:300, one episode per home in each split (twins), so that episodes are nearly independent
    val: {scenes: "100:300", per_scene: 1, seed: 4, sha256: 86a0f49c90450c285d225ed78156cbeed41ec9f35da521a80ed2289a75742693}
    val_hard: {twin_of: val, episodes: 200, sha256: 3c6daf1d251457beaacad339bd751eb33273c887d333ddabea18b1d7972a54ec}
# The settings every table of the bench runs at (as version 3): a navigate preset and agent overrides for
# every agent. The robot at 320x240 (cpu_bench), NVSM at 128 px; VCICN waits for its completions (ours: the
# paper runs it beside the main loop), so that a rerun repeats the rows.
bench:
  config: cpu_bench
  agent_set: [nvsm.image_size=128, vcicn.asynchronous=false]
# The paper's tables: the agents of each (navigate bench --table), the agent every other is paired
# against, and the set it reports on by default.
tables:
  II:
    set: test
    baseline: mod_iin
    agents: [mod_iin, gaussnav, ieve, frontier_greedy, no_nvsm, no_vcicn, splatsearch, oracle]
  III:
    set: tune
    baseline: splatsearch
    agents: [splatsearch, no_nvsm, no_vcicn, no_scs, no_vcs, n_r4, n_r12, r_v0.5, r_v2]
