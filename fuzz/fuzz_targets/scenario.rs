//! `Scenario::from_toml` on arbitrary text: returns, errors say something, and an
//! accepted scenario passes its own validation again.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scenarios::Scenario;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match Scenario::from_toml(&text, Path::new("fuzz.toml")) {
        Ok(s) => assert_eq!(s.validate(), Ok(()), "accepted scenario fails validation"),
        Err(e) => assert!(!e.to_string().is_empty(), "empty error message"),
    }
});
