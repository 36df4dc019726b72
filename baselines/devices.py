"""The torch device a run trains on, as ``--device`` names it."""

from __future__ import annotations

DEVICE_TYPES = ("cpu", "cuda", "mps")


def torch_device(text: str, name: str = "--device") -> str:
    """``text`` as torch names the device (``"auto"``: CUDA if this machine has it, else the CPU);
    a device this machine does not have is a ``ValueError`` naming ``name``."""
    import torch

    if text == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    try:
        device = torch.device(text)
    except RuntimeError as exc:
        raise ValueError(f"{name} {text!r} is not a torch device: {exc}") from None
    if device.type not in DEVICE_TYPES:
        raise ValueError(f"{name} must be one of cpu, cuda, cuda:N, mps or auto, got {text!r}")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{name} {text!r}: CUDA is not available on this machine (torch {torch.__version__} "
                             f"{'has no CUDA build' if torch.version.cuda is None else 'finds no GPU'}); use {name} cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"{name} {text!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"{name} {text!r}: MPS is not available on this machine; use {name} cpu")
    return str(device)
