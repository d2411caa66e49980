"""Converts torchvision ResNet18 ImageNet weights (a `.pth` state dict, e.g.
resnet18-f37072fd.pth from torchvision's model zoo) into the safetensors file that
`fovea train --resnet18-weights` reads. Nothing is downloaded: pass the file you have.

    .deps/venv/bin/python scripts/convert-resnet18.py resnet18-f37072fd.pth resnet18.safetensors
"""

import sys

import torch
from safetensors.torch import save_file


def main():
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    state = torch.load(sys.argv[1], map_location="cpu", weights_only=True)
    if "state_dict" in state:
        state = state["state_dict"]
    tensors = {k: v.contiguous().float() for k, v in state.items()
               if not k.startswith("fc.") and not k.endswith("num_batches_tracked")}
    if "conv1.weight" not in tensors:
        raise SystemExit(f"{sys.argv[1]} does not look like a torchvision ResNet18 state dict")
    save_file(tensors, sys.argv[2])
    print(f"{len(tensors)} tensors → {sys.argv[2]}")


if __name__ == "__main__":
    main()
