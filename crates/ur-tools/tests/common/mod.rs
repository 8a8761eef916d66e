//! Shared set-up of the command-line tests: an emulator on ephemeral loopback ports.

use ur_emulator::{Emulator, EmulatorConfig};

/// An emulator on 127.0.0.1 with every port picked by the OS, unlocking allowed at once.
pub fn emulator() -> Emulator {
    let mut cfg = EmulatorConfig::ephemeral();
    cfg.world.unlock_delay_s = 0.0;
    Emulator::start(cfg).expect("emulator starts")
}
