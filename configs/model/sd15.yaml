# VCICN full-size preset: SD1.5-inpainting UNet (9 input channels) + AnimateDiff motion modules, the
# architecture of MVInpainter-O (the paper's initialisation, section V.B). Point the two paths at local
# diffusers folders to load real weights (or convert an MVInpainter-O checkpoint with
# `splatsearch vcicn convert`); with both null the architecture is built with random weights.
name: sd15
resolution: 256           # MVInpainter-O 256x256
# sd_inpaint_path: /models/stable-diffusion-inpainting (unet/ vae/ text_encoder/ tokenizer/)
# motion_adapter_path: /models/animatediff-motion-adapter-v1-5-3
unet:                     # SD1.5 UNet2DConditionModel config + AnimateDiff v3 MotionAdapter config
  block_out_channels: [320, 640, 1280, 1280]
  down_block_types: [CrossAttnDownBlockMotion, CrossAttnDownBlockMotion, CrossAttnDownBlockMotion, DownBlockMotion]
  up_block_types: [UpBlockMotion, CrossAttnUpBlockMotion, CrossAttnUpBlockMotion, CrossAttnUpBlockMotion]
  layers_per_block: 2
  norm_num_groups: 32
  cross_attention_dim: 768
  num_attention_heads: 8
  motion_num_attention_heads: 8
  motion_max_seq_length: 32
  use_motion_mid_block: false
vae:                      # SD1.5 VAE
  block_out_channels: [128, 256, 512, 512]
  down_block_types: [DownEncoderBlock2D, DownEncoderBlock2D, DownEncoderBlock2D, DownEncoderBlock2D]
  up_block_types: [UpDecoderBlock2D, UpDecoderBlock2D, UpDecoderBlock2D, UpDecoderBlock2D]
  layers_per_block: 2
  norm_num_groups: 32
  latent_channels: 4
  sample_size: 512
  scaling_factor: 0.18215
text_encoder:             # CLIP ViT-L/14 text tower
  hidden_size: 768
  intermediate_size: 3072
  num_hidden_layers: 12
  num_attention_heads: 12
  vocab_size: 49408
  max_position_embeddings: 77
  projection_dim: 768
  hidden_act: quick_gelu
scheduler:                # MVInpainter-O: DDPM scaled_linear 0.00085..0.012, epsilon
  num_train_timesteps: 1000
  beta_start: 0.00085
  beta_end: 0.012
  beta_schedule: scaled_linear
  prediction_type: epsilon
  clip_sample: false
