"""afford: oriented affordance frames, few-demo diffusion sub-policies and
self-progress composition for long-horizon manipulation (Rana et al., CoRL 2025)."""

__version__ = "0.1.0"
