"""Real-time runtime: ACE replay at 2-s ticks, RegD over CAN, the BES emulator (docs/runtime.md)."""
