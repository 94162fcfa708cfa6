# VCICN tiny preset: random init, trains on a 2-core CPU in minutes. NOT from the paper: a scaled-down
# copy of the sd15 architecture (same blocks, channel order, Ref-KV, motion modules) for tests,
# quickstarts and CI. Sizes: the smallest that keep sd15's block layout.
unet:                     # UNetMotionModel (~1.7 M parameters)
  block_out_channels: [32, 64]
  down_block_types: [CrossAttnDownBlockMotion, DownBlockMotion]
  up_block_types: [UpBlockMotion, CrossAttnUpBlockMotion]
  layers_per_block: 2
  norm_num_groups: 8
  cross_attention_dim: 32
  num_attention_heads: 2
  motion_num_attention_heads: 2
  motion_max_seq_length: 32
  use_motion_mid_block: true
vae:                      # AutoencoderKL with 4 down blocks: SD's /8 latent
  block_out_channels: [16, 16, 32, 32]
  down_block_types: [DownEncoderBlock2D, DownEncoderBlock2D, DownEncoderBlock2D, DownEncoderBlock2D]
  up_block_types: [UpDecoderBlock2D, UpDecoderBlock2D, UpDecoderBlock2D, UpDecoderBlock2D]
  layers_per_block: 1
  norm_num_groups: 8
  latent_channels: 4
  scaling_factor: 0.18215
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
