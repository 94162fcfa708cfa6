# The f = 4 recipe, measured and not shipped: the tiny_f4_taesd model (configs/model/tiny_f4_taesd.yaml)
# trained from scratch on the embedded homes' harvest at 128 px, on a 2-core CPU. NOT the paper's recipe
# (paper.yaml): no weights can be downloaded here. Values are ours; docs/history/vcicn.md says what was measured
# (the VAE's 31 dB on held-out homes; the UNet on it scores 2.8 dB below the shipped f = 8 model). The UNet's
# values are embedded.yaml's, not tuned at f = 4. Nothing here was chosen on a val, tune or test home.
model: tiny_f4_taesd           # its VAE's ceiling beat tiny_f4's (28.5 vs 24.0 dB on held-out home train/106)
resolution: 128                # the bench's NVSM views (agent nvsm.image_size=128)
train_batch_size: 2
max_train_steps: 1200
learning_rate: 1.0e-3
lr_warmup_steps: 100
checkpointing_steps: 200
checkpoints_total_limit: 2
validation_steps: 200
validation_inference_steps: 10
validation_guidance_scale: 1.0 # the agent's (splatsearch/agent.py VCICNRunConfig)
# the VAE's schedule, chosen on held-out train home 106 and tests/data/vcicn_heldout_sample.tar (the 30.99 dB
# run, docs/history/vcicn.md); then reported, not chosen, on held-out train homes 107:116: 31.1 dB (43 min on one core)
vae_pretrain_steps: 24000      # the ceiling was flat from 5,000 to 6,000 at a constant rate
vae_lr_decay_steps: 8000       # a half-cosine to 0 over the last 8,000 lifted it (27.9 -> 29.6 dB on the sample)
vae_learning_rate: 2.0e-3
vae_gradient_weight: 1.0
vae_crop: 64                   # 4x fewer pixels per step; the VAE has no attention, so it runs on whole views
vae_checkpointing_steps: 250
