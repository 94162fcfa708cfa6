# Table III ablation: SplatSearch w/o vcicn (use_vcicn: false).
use_vcicn: false
