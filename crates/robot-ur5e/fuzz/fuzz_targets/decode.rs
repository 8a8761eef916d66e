//! Fuzz target for the RTDE decoder: `cargo +nightly fuzz run decode` in `crates/robot-ur5e`.
//!
//! The first byte picks the context (sender and protocol version), the rest is a byte
//! stream decoded package by package. Decoding must never panic, never report using more
//! bytes than it was given, and every decoded package must encode back to bytes that decode
//! to the same package.

#![no_main]

use libfuzzer_sys::fuzz_target;
use robot_ur5e::codec::{self, Context, ProtocolVersion, Sender};

fuzz_target!(|data: &[u8]| {
    let Some((&selector, mut buf)) = data.split_first() else { return };
    let ctx = Context {
        sender: if selector & 1 == 0 { Sender::Client } else { Sender::Server },
        version: if selector & 2 == 0 { ProtocolVersion::V1 } else { ProtocolVersion::V2 },
    };
    while let Ok(Some((pkg, used))) = codec::decode(buf, ctx) {
        assert!(used >= codec::HEADER_LEN && used <= buf.len());
        let mut again = Vec::new();
        if codec::encode(&pkg, &mut again).is_ok() {
            let (back, n) = codec::decode(&again, ctx).expect("re-encoded bytes decode").expect("complete");
            assert_eq!(n, again.len());
            // NaN frequencies compare unequal; compare the bytes instead.
            let mut twice = Vec::new();
            codec::encode(&back, &mut twice).expect("encodes");
            assert_eq!(again, twice);
        }
        buf = &buf[used..];
    }
});
