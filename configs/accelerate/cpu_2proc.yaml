# Two data-parallel processes on a CPU-only machine (torchrun + gloo), the path that later scales to GPUs:
#   accelerate launch --config_file configs/accelerate/cpu_2proc.yaml train/finetune.py --config tiny ...
# distributed_type MULTI_GPU makes accelerate start torchrun; train/finetune.py creates its Accelerator with
# cpu=True when no accelerator is present, so the processes form a gloo group on the CPU. (accelerate's own
# MULTI_CPU type / `--cpu --num_processes 2` needs MPI and otherwise starts a single process.)
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_machines: 1
num_processes: 2
machine_rank: 0
mixed_precision: "no"
dynamo_config:
  dynamo_backend: "NO"
gpu_ids: all
main_training_function: main
rdzv_backend: static
same_network: true
use_cpu: false
