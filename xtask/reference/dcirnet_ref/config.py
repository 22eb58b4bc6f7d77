"""DCIRNet configuration (docs/design.md#configurations, #open-choices).

The JSON form is the one stored in safetensors metadata under the key ``dcirnet.config``
(next to ``format`` = ``dcirnet/1``).  Key order and spelling are part of the format.
``dcirnet.net_size`` (optional) holds the size the model was trained at, which the engine runs
it at by default: ``{"height":H,"width":W}`` (``net_size_json``).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import List

FORMAT = "dcirnet/1"
CONFIG_KEY = "dcirnet.config"
NET_SIZE_KEY = "dcirnet.net_size"
MAX_NET_SIDE = 8192  # the engine refuses larger sides (src/model/config.rs)


def net_size_json(height: int, width: int) -> str:
    """The ``dcirnet.net_size`` metadata value of a model trained at ``height x width``."""
    if not (1 <= height <= MAX_NET_SIDE and 1 <= width <= MAX_NET_SIDE):
        raise ValueError(f"net size {height}x{width}: sides must be 1..{MAX_NET_SIDE}")
    return json.dumps({"height": int(height), "width": int(width)}, separators=(",", ":"))

FUSION_GATES = ("sigmoid", "softmax")
FUSION_MODES = ("concat", "sum")


@dataclass
class DcirConfig:
    # Swin backbone
    embed_dim: int = 96
    depths: List[int] = field(default_factory=lambda: [2, 2, 6, 2])
    num_heads: List[int] = field(default_factory=lambda: [3, 6, 12, 24])
    window_size: int = 7
    shift_size: int = 3
    mlp_ratio: int = 4
    patch_size: int = 4
    in_chans: int = 3
    # UPerNet decoder
    decoder_channels: int = 512
    pool_scales: List[int] = field(default_factory=lambda: [1, 2, 3, 6])
    # refinement
    refine_channels: int = 32
    cspn_steps: int = 12
    cspn_kernels: List[int] = field(default_factory=lambda: [3, 5, 7])
    # fusion (docs/design.md#open-choices)
    fusion_gate: str = "sigmoid"   # "sigmoid" (default) | "softmax" (softmax over the h*w positions)
    fusion_mode: str = "concat"    # "concat" (CMX ChannelEmbed on 2C) | "sum" (R'+D', identity skip)

    def __post_init__(self):
        self.depths = [int(d) for d in self.depths]
        self.num_heads = [int(h) for h in self.num_heads]
        self.pool_scales = [int(s) for s in self.pool_scales]
        self.cspn_kernels = [int(k) for k in self.cspn_kernels]
        self.validate()

    # ------------------------------------------------------------------ helpers
    @property
    def num_stages(self) -> int:
        return len(self.depths)

    @property
    def stage_channels(self) -> List[int]:
        return [self.embed_dim * 2 ** i for i in range(self.num_stages)]

    def validate(self) -> None:
        if len(self.depths) != len(self.num_heads):
            raise ValueError("depths and num_heads must have the same length")
        for c, h in zip(self.stage_channels, self.num_heads):
            if c % h:
                raise ValueError(f"stage channels {c} not divisible by heads {h}")
        if self.fusion_gate not in FUSION_GATES:
            raise ValueError(f"fusion_gate must be one of {FUSION_GATES}, got {self.fusion_gate!r}")
        if self.fusion_mode not in FUSION_MODES:
            raise ValueError(f"fusion_mode must be one of {FUSION_MODES}, got {self.fusion_mode!r}")
        for k in self.cspn_kernels:
            if k % 2 != 1:
                raise ValueError("cspn kernels must be odd")
        if not (0 <= self.shift_size < self.window_size):
            raise ValueError("shift_size must be in [0, window_size)")

    # ------------------------------------------------------------------ presets
    @classmethod
    def paper(cls, **kw) -> "DcirConfig":
        """Paper configuration: Swin-T, UPerNet 512, Cr 32."""
        return cls(**kw)

    @classmethod
    def tiny(cls, **kw) -> "DcirConfig":
        """CPU-trainable configuration (docs/design.md#configurations)."""
        base = dict(embed_dim=32, depths=[2, 2, 2, 2], num_heads=[1, 2, 4, 8],
                    decoder_channels=64, refine_channels=16)
        base.update(kw)
        return cls(**base)

    @classmethod
    def micro(cls, **kw) -> "DcirConfig":
        """Tiny widths with depths (1,1,2,1): unit tests only."""
        base = dict(embed_dim=32, depths=[1, 1, 2, 1], num_heads=[1, 2, 4, 8],
                    decoder_channels=64, refine_channels=16)
        base.update(kw)
        return cls(**base)

    @classmethod
    def preset(cls, name: str) -> "DcirConfig":
        try:
            return {"paper": cls.paper, "tiny": cls.tiny, "micro": cls.micro}[name]()
        except KeyError:
            raise ValueError(f"unknown preset {name!r} (paper, tiny, micro)") from None

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        return asdict(self)

    def to_json(self) -> str:
        """Compact JSON in field order, e.g.
        {"embed_dim":32,"depths":[2,2,2,2],...,"fusion_gate":"sigmoid","fusion_mode":"concat"}"""
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, d: dict) -> "DcirConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown config keys: {sorted(unknown)}")
        missing = names - set(d)
        if missing:
            raise ValueError(f"missing config keys: {sorted(missing)}")
        return cls(**d)

    @classmethod
    def from_json(cls, s: str) -> "DcirConfig":
        return cls.from_dict(json.loads(s))
