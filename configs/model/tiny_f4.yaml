# VCICN tiny preset at f = 4: the tiny preset with a VAE of 3 blocks, so a 128 px view is a
# 32x32x4 latent (the f = 8 VAE's 16x16 cannot keep texture), and a UNet of 3 levels sized for the
# agent's 1 s per 8-view call at 128 px. NOT from the paper (SD1.5's VAE is f = 8): the sizes were
# chosen here by `vcicn bench` speed and the VAE's ceiling on held-out train home 106 (no val, tune or
# test home; docs/history/vcicn.md).
name: tiny_f4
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
vae:                      # AutoencoderKL with 3 down blocks: a /4 latent; fully convolutional
  block_out_channels: [16, 32, 64]
  down_block_types: [DownEncoderBlock2D, DownEncoderBlock2D, DownEncoderBlock2D]
  up_block_types: [UpDecoderBlock2D, UpDecoderBlock2D, UpDecoderBlock2D]
  layers_per_block: 1
  mid_block_add_attention: false  # self-attention over 32x32 latents doubled the decoder's time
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
