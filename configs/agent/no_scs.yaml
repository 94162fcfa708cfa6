# Table III ablation: SplatSearch w/o scs (use_scs: false).
use_scs: false
