"""PyTorch reference of DCIRNet (docs/design.md).  See xtask/reference/README.md."""
from .config import CONFIG_KEY, FORMAT, DcirConfig
from .model import DcirNet, count_parameters, part_counts

__all__ = ["DcirConfig", "DcirNet", "count_parameters", "part_counts", "FORMAT", "CONFIG_KEY"]
