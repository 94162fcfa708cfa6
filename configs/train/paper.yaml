# The paper's recipe (section V.B): from MVInpainter-O, 10k steps, batch 64, lr 1e-4, early stopping.
# Batch 64 = train_batch_size x gradient_accumulation_steps x processes: 8 x 8 x 1 here (one GPU, as the
# paper's RTX 4090); on 8 GPUs use --gradient_accumulation_steps 1.
# Point pretrained_model_name_or_path at a converted MVInpainter-O folder (splatsearch vcicn convert).
# It states only what differs from train/config.py's defaults, which are the paper's and MVInpainter's
# (10k steps, lr 1e-4, AdamW weight decay 0.01, clipping 1.0, constant LR after 500 warm-up steps,
# LoRA rank = alpha = 128, no EMA, prompt dropout 0.15, a checkpoint every 2000 steps, CFG 7.5).
model: sd15
resolution: 256                # MVInpainter-O 256
train_batch_size: 8            # not stated in the paper (only the total, 64)
gradient_accumulation_steps: 8
# mixed precision comes from accelerate: MVInpainter trains in fp16 (accelerate launch --mixed_precision fp16)
gradient_checkpointing: true   # MVInpainter
trainable: lora                # MVInpainter: motion modules + LoRA rank 128 (the paper does not say)
dataloader_num_workers: 4
checkpoints_total_limit: 3
validation_batches: 8
validation_inference_steps: 50
early_stopping_patience: 4     # paper uses early stopping; its patience is not given
