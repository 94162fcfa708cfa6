# tiny_f4 with diffusers' AutoencoderTiny instead of AutoencoderKL (under comparison): TAESD's
# blocks have no GroupNorm, and in a first probe its reconstructions improved faster per second of
# training. NOT from the paper (SD1.5's VAE is f = 8). Chosen on train homes only: trained on train 0:6,
# compared on held-out train home 106 (no val, tune or test home); docs/history/vcicn.md.
name: tiny_f4_taesd
unet:                     # UNetMotionModel; cross-attention (text) and Ref-KV at 16x16
  block_out_channels: [16, 32, 64]
  down_block_types: [DownBlockMotion, CrossAttnDownBlockMotion, DownBlockMotion]
  up_block_types: [UpBlockMotion, CrossAttnUpBlockMotion, UpBlockMotion]
  layers_per_block: 1
  norm_num_groups: 8
  cross_attention_dim: 32
  num_attention_heads: 2
  motion_num_attention_heads: 2
  motion_max_seq_length: 32
  use_motion_mid_block: true
vae:                      # diffusers' AutoencoderTiny (TAESD's norm-free blocks), 3 blocks: a /4 latent
  _class_name: AutoencoderTiny
  encoder_block_out_channels: [16, 16, 16]   # TAESD's blocks keep one width; 16 for the 1 s budget
  decoder_block_out_channels: [16, 16, 16]
  num_encoder_blocks: [1, 2, 2]
  num_decoder_blocks: [2, 2, 1]
  latent_channels: 4
  scaling_factor: 1.0
text_encoder:             # CLIPTextModel, with the character-level tokenizer built locally (514 ids)
  hidden_size: 32
  intermediate_size: 64
  num_hidden_layers: 2
  num_attention_heads: 2
  vocab_size: 514
  max_position_embeddings: 77
  projection_dim: 32
scheduler:                # MVInpainter-O's training schedule
  num_train_timesteps: 1000
  beta_start: 0.00085
  beta_end: 0.012
  beta_schedule: scaled_linear
  prediction_type: epsilon
  clip_sample: false
