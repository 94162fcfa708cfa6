# The paper's recipe (section V.B): from MVInpainter-O, 10k steps, batch 64, lr 1e-4, early stopping.
# Batch 64 = train_batch_size x gradient_accumulation_steps x processes: 8 x 8 x 1 here (one GPU, as the
# paper's RTX 4090); on 8 GPUs use --gradient_accumulation_steps 1.
# Point pretrained_model_name_or_path at a converted MVInpainter-O folder (splatsearch vcicn convert).
model: sd15
pretrained_model_name_or_path: null
resolution: 256                # MVInpainter-O 256
num_views: 8                   # N_R = 8
train_batch_size: 8            # not stated in the paper (only the total, 64)
gradient_accumulation_steps: 8
max_train_steps: 10000         # paper
learning_rate: 1.0e-4          # paper
adam_weight_decay: 0.01        # MVInpainter (the paper does not say)
max_grad_norm: 1.0             # MVInpainter
lr_scheduler: constant_with_warmup   # MVInpainter
lr_warmup_steps: 500                 # MVInpainter
# mixed precision comes from accelerate: MVInpainter trains in fp16 (accelerate launch --mixed_precision fp16)
gradient_checkpointing: true   # MVInpainter
trainable: lora                # MVInpainter: motion modules + LoRA rank 128 (the paper does not say)
lora_rank: 128
lora_alpha: 128                # not stated anywhere we read: alpha = rank (scale 1)
use_ema: false                 # MVInpainter
prompt_dropout: 0.15           # MVInpainter
dataloader_num_workers: 4
checkpointing_steps: 2000      # MVInpainter
checkpoints_total_limit: 3
validation_steps: 500          # not from the paper
validation_batches: 8
validation_inference_steps: 50
validation_guidance_scale: 7.5 # MVInpainter, novel views
early_stopping_patience: 4     # paper uses early stopping; its patience is not given
report_to: tensorboard
seed: 0
