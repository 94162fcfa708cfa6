# Table III ablation: SplatSearch w/o vcs (use_vcs: false).
use_vcs: false
