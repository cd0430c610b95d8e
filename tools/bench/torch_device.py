"""The reference scripts' --device option: PyTorch on the CPU (with --threads threads) or on a
CUDA GPU, with a synchronise for timing. On CUDA, --cuda-math f32 (the default) turns TF32 off so
CUDA computes in full f32 like las-vk; --cuda-math default leaves PyTorch's own settings (cuDNN
convolutions may use TF32), which is what a user gets without touching them.
LAS_VK_REFERENCE_CUDA_MATH sets the default, so the benches can pick it without a flag."""

import os
import sys
from dataclasses import dataclass

import torch


def add_device_argument(ap):
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu",
                    help="where PyTorch runs (cuda: the first CUDA GPU; --threads still sets the CPU threads)")
    ap.add_argument("--cuda-math", choices=["f32", "default"],
                    default=os.environ.get("LAS_VK_REFERENCE_CUDA_MATH", "f32"),
                    help="f32: TF32 off (the parity setting); default: PyTorch's own TF32 settings")


@dataclass
class Device:
    torch: torch.device
    name: str

    def sync(self):
        """Waits for queued GPU work, so the host clock brackets it."""
        if self.torch.type == "cuda":
            torch.cuda.synchronize(self.torch)


def select_device(args):
    torch.set_num_threads(args.threads)
    if args.device == "cpu":
        return Device(torch.device("cpu"), f"CPU, {args.threads} threads")
    if not torch.cuda.is_available():
        sys.exit(f"error: --device cuda: this torch {torch.__version__} sees no CUDA GPU")
    if args.cuda_math == "f32":
        torch.backends.cuda.matmul.allow_tf32 = False
        torch.backends.cudnn.allow_tf32 = False
    math = "TF32 off" if args.cuda_math == "f32" else "PyTorch default math"
    return Device(torch.device("cuda:0"), f"CUDA {torch.cuda.get_device_name(0)}, {math}")
