"""Task logic and metrics (3D pointing, sphere manipulation, Fitts throughput, latency,
decoupling, noise amplification). numpy only. Filled in by the environments issue."""
