//! Shared test helpers. `test_device!` writes a test once over a backend and
//! instantiates it per device (candle's `test_device!`); the CUDA backend
//! adds its arm when it lands.

#![allow(dead_code)]

use std::path::PathBuf;

/// `test_device!(name, function)` makes `name::cpu`, calling `function(Device::Cpu)`.
#[macro_export]
macro_rules! test_device {
    ($name:ident, $f:ident) => {
        mod $name {
            #[test]
            fn cpu() {
                super::$f(blaze_host::sim::Device::Cpu)
            }
        }
    };
}

/// A fresh, empty scratch directory for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("blaze-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}
