"""Records what the original implementation predicts for each golden case.

For every CASE folder given, loads CASE/pretrained_model (written by fovea's exporter) with
the original code's own `FlarePolicy.from_pretrained(..., strict=True)`, runs it on
CASE/inputs.safetensors (fovea's `policy predict` names) from the given initial noise, and writes
CASE/outputs.safetensors: `action` (B, K, A) unnormalised, and for gaze variants `gaze`
(B, T, 1, 2), the original's `pred_eyes`. Run by record.sh, which puts the original's
`lerobot` package and its dependencies on the path; nothing of the original is kept here.
"""

import json
import sys
from pathlib import Path
from unittest import mock

import torch
from safetensors.torch import load_file, save_file

from lerobot.common.policies.flare.modeling_flare import FlarePolicy


def offline_imagenet_weights():
    """The original builds its ResNet18s from ImageNet weights before loading the folder's over
    them (strictly, so that none survives); offline, hand it untrained ones instead."""
    import segmentation_models_pytorch.encoders as smp_encoders
    import torchvision

    def untrained(*args, **kwargs):
        return torchvision.models.resnet18(weights=None).state_dict()

    def no_hub(*args, **kwargs):
        raise OSError("offline")

    return [
        mock.patch("torchvision.models._api.load_state_dict_from_url", untrained),
        mock.patch.object(smp_encoders, "load_url", untrained),
        mock.patch.object(smp_encoders, "hf_hub_download", no_hub),
    ]


def record(case: Path, models: Path) -> dict:
    patches = offline_imagenet_weights()
    for p in patches:
        p.start()
    try:
        policy = FlarePolicy.from_pretrained(str(models / case.name / "pretrained_model"), strict=True)
    finally:
        for p in patches:
            p.stop()
    policy.eval()
    stored = case / "inputs.safetensors"
    # The paper case's inputs lie beside its weights (fovea draws them again from their seed).
    inputs = load_file(str(stored if stored.exists() else models / case.name / "inputs.safetensors"))
    noise = inputs.pop("noise")
    with torch.no_grad():
        observation = policy.normalize_inputs(dict(inputs))
        condition, vision = policy.flow.net.prepare_global_conditioning(observation)
        # The original draws its initial sample with torch.randn: hand it the case's noise.
        with mock.patch.object(torch, "randn", lambda *args, **kwargs: noise.clone()):
            sample = policy.flow.conditional_sample(noise.shape[0], global_cond=condition)
        actions = policy.unnormalize_outputs({"action": sample})["action"]
    outputs = {"action": actions.contiguous()}
    if "pred_eyes" in vision:
        outputs["gaze"] = vision["pred_eyes"].contiguous()
    save_file(outputs, str(case / "outputs.safetensors"))
    return {name: list(t.shape) for name, t in outputs.items()}


if __name__ == "__main__":
    models = Path(sys.argv[1])
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.set_num_threads(1)
    for case in map(Path, sys.argv[2:]):
        print(case.name, json.dumps(record(case, models)))
