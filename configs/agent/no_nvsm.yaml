# Table III ablation: SplatSearch w/o nvsm (use_nvsm: false).
use_nvsm: false
