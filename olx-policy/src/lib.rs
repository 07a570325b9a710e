//! olx-policy: the Diffusion Policy in candle.
